"""The ``PressureSolver`` interface: a solver owns the order of one time step (as SPlisHSPlasH's
``TimeStep`` does), using the shared stages of the ``Simulation`` (grid, density, effects, time step,
integration, boundaries, emission). WCSPH only adds a pressure acceleration; DFSPH will override
``step`` to put its two solves around the effects."""
from __future__ import annotations

from typing import TYPE_CHECKING

from ...settings import Setting

if TYPE_CHECKING:  # pragma: no cover
    from ..simulation import Simulation


class PressureSolver:
    """Base class. Subclasses set ``name`` and ``SETTINGS`` and implement ``pressure_acceleration``
    (or override ``step`` entirely)."""

    name = "base"
    #: settings this solver declares (scene validation and ``sim.set`` derive from them)
    SETTINGS: tuple[Setting, ...] = ()
    #: whether the solver needs the neighbour grid and summation density
    needs_neighbours = True
    #: the fewest particles whose step this solver runs on more than one thread on numba's OpenMP layer
    #: (``Simulation.step``; on TBB 2 threads were faster than 1 from about 500 particles on, whatever the
    #: solver: ``simulation.TBB_PARALLEL_MIN``). Below it a step is faster on one: each parallel
    #: loop wakes numba's sleeping OpenMP workers
    #: (OMP_WAIT_POLICY=PASSIVE, fountain_sim/__init__.py), about 60 us a loop on these 2-core virtual
    #: machines, and a step runs 20 to 50 loops. Measured 2026-12-14 with ``fountain_bench throughput
    #: --scenes dam_break --sizes 8000,12000,16000,24000 --steps 100 --threads 1`` against ``--threads
    #: 2``: WCSPH's 2-thread step was no faster up to 15k particles and 1.0-1.3x at 22k.
    parallel_min_particles = 20000

    def __init__(self, sim: "Simulation"):
        self.sim = sim
        #: iterations of the last solve (1 for a one-pass scheme, 0 for none)
        self.iterations = 0

    def sound_speed(self) -> float:
        """Numerical speed of sound [m/s] used by the CFL condition (0: incompressible or none)."""
        return 0.0

    def damping_sound_speed(self) -> float:
        """The speed of sound [m/s] Monaghan's artificial viscosity scales with (``sound_speed``;
        DFSPH, which has none, gives the one its time step implies)."""
        return self.sound_speed()

    def on_change(self, key: str, value) -> None:
        """A live setting of this solver changed (values are read from ``sim.values`` anyway)."""

    #: the effect classes this solver takes over (``absorbs``)
    ABSORBS: tuple[type, ...] = ()

    def absorbs(self, effect) -> bool:
        """Whether this solver takes ``effect`` over (an instance of one of ``ABSORBS``): it adds the
        effect's acceleration in passes of its own that already walk the pairs (WCSPH's pressure pass,
        DFSPH's pair rows), and the forces stage skips the effect's ``accelerate`` (``Simulation`` asks
        once per effect when it assembles the step). None by default."""
        return isinstance(effect, self.ABSORBS)

    def pressure_acceleration(self) -> None:
        """Add the pressure acceleration to ``sim.pool.acceleration`` (after density is known)."""

    def step(self) -> float:
        """One time step; returns dt [s]. Symplectic Euler, the report's Fig. 8."""
        sim = self.sim
        sim.update_neighbours()
        sim.compute_density()
        sim.apply_effects()
        with sim.timed("pressure"):
            self.pressure_acceleration()
        dt = sim.choose_dt(self.sound_speed())
        sim.integrate(dt)
        sim.enforce_boundaries(dt)
        sim.emit(dt)
        return dt


class NoPressure(PressureSolver):
    """No pressure at all: ballistic spray (the ``jet`` scene). Builds no grid unless an effect asks."""

    name = "none"
    needs_neighbours = False
