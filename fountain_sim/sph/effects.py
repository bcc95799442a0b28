"""Non-pressure effects behind one interface (like SPlisHSPlasH's non-pressure force models, or
PySPH's equations). A scene lists the effects it wants; the step is assembled once from that list,
so an effect that is not listed costs nothing: its kernels are never launched.

An effect declares its ``SETTINGS``, whether it ``needs_neighbours`` (then the simulation builds the
grid and summation density), and implements ``accelerate`` (add to the acceleration before
integration) and/or ``after_integration`` (act on positions and velocities, e.g. a floor).
Each launch is counted in ``sim.stats()['calls'][name]``.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

from numba import njit, prange

from ..settings import Setting
from .kernels import FASTMATH, LIGHT_PARALLEL_MIN, kernel_grad_factor, slot, viscosity_laplacian

if TYPE_CHECKING:  # pragma: no cover
    from .simulation import Simulation


class Effect:
    name = "effect"
    SETTINGS: tuple[Setting, ...] = ()
    needs_neighbours = False

    def __init__(self, sim: "Simulation"):
        self.sim = sim

    def on_change(self, key: str, value) -> None:
        """A live setting of this effect changed (values are read from ``sim.values`` anyway)."""

    def accelerate(self) -> None:
        """Add this effect's acceleration to ``sim.pool.acceleration``."""

    def uniform_acceleration(self) -> tuple[float, float, float] | None:
        """The acceleration [m/s^2] this effect gives every particle alike, or None. The simulation adds
        it while it resets the accelerations, in the same pass (a loop of its own would cost one more
        pass over the particles and, on more threads, one more wake-up of the workers)."""
        return None

    def after_integration(self, dt: float) -> None:
        """Act on the integrated positions/velocities (collisions)."""

    def max_dt(self) -> float:
        """The largest time step [s] this effect stays stable at (``choose_dt`` takes the minimum)."""
        return math.inf


# ---------------------------------------------------------------------------------------- gravity
class Gravity(Effect):
    """Uniform body acceleration; z-up frames (REP 103), so the default points along -z."""

    name = "gravity"
    SETTINGS = (Setting("gravity", "float[]", [0.0, 0.0, -9.81], "gravitational acceleration", unit="m/s^2",
                        minimum=-1000.0, maximum=1000.0, length=3),)

    def uniform_acceleration(self) -> tuple[float, float, float]:
        g = self.sim.values["gravity"]
        return g[0], g[1], g[2]


# -------------------------------------------------------------------------------------- viscosity
@njit(cache=True, fastmath=FASTMATH, inline="always")
def viscosity_weight(mass_j, density_j, r, h):
    """m_j / rho_j lap W(r) [1/m^2]: pair j's weight in the velocity Laplacian
    sum_j m_j / rho_j (v_j - v_i) lap W_ij (``_laplacian_viscosity``; WCSPH's pressure pass and DFSPH's
    pair rows use the same weight)."""
    return mass_j / density_j * viscosity_laplacian(r, h)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _laplacian_viscosity(pos, vel, mass, density, n, nbr, nbr_count, h, nu, acc):
    """a_i += nu sum_j m_j / rho_j (v_j - v_i) lap W_ij: the report's Fig. 6 (Mueller et al. 2003
    eq. 14) divided by m_i, with Mueller's viscosity-kernel Laplacian."""
    for i in prange(n):
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(nbr_count[i]):
            j = slot(nbr[i, k])
            d0 = xi - pos[j, 0]
            d1 = yi - pos[j, 1]
            d2 = zi - pos[j, 2]
            f = viscosity_weight(mass[j], density[j], math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h)
            ax += f * (vel[j, 0] - vel[i, 0])
            ay += f * (vel[j, 1] - vel[i, 1])
            az += f * (vel[j, 2] - vel[i, 2])
        acc[i, 0] += nu * ax
        acc[i, 1] += nu * ay
        acc[i, 2] += nu * az


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def viscosity_from_rows(vel, n, offset, nbr_count, weight, nu, acc):
    """``_laplacian_viscosity`` from weights stored per pair, weight[i, k] = ``viscosity_weight`` of
    pair (i, i + offset[i, k]) (DFSPH's pair rows, ``pairs.PairCache.viscous``, filled with the gradients
    after the density pass): no positions, square roots or kernels, only the neighbours' velocities. The
    peer dam break's DFSPH second at 2 threads: the forces stage 5.6-6.3 -> 2.2-2.3 ms a step, the fill
    0.9 ms dearer (docs/speed.md, *Twentieth session*; ``docs/experiments/viscosity_rows.py`` times the
    passes alone)."""
    for i in prange(n):
        ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(nbr_count[i]):
            j = slot(i + offset[i, k])
            w = weight[i, k]
            ax += w * (vel[j, 0] - ui)
            ay += w * (vel[j, 1] - vi)
            az += w * (vel[j, 2] - wi)
        acc[i, 0] += nu * ax
        acc[i, 1] += nu * ay
        acc[i, 2] += nu * az


class Viscosity(Effect):
    """The report's viscosity force (its Fig. 6): kinematic viscosity times the SPH Laplacian of
    velocity. Fluid-fluid only (walls are free-slip). The solvers take it over
    (``PressureSolver.absorbs``), so there ``accelerate`` is not called: WCSPH adds it in its own
    pressure pass (one walk of the lists for both), DFSPH from weights stored in its pair rows
    (``viscosity_from_rows``)."""

    name = "viscosity"
    needs_neighbours = True
    SETTINGS = (Setting("fluid.viscosity", "float", 1e-3, "kinematic viscosity nu of the Laplacian term",
                        unit="m^2/s", minimum=0.0, maximum=10.0),)

    @classmethod
    def absorbed_nu(cls, sim: "Simulation") -> float:
        """The kinematic viscosity nu [m^2/s] the solver adds itself: ``fluid.viscosity`` if the solver took
        this effect over (``sim.absorbed``, ``PressureSolver.absorbs``), else 0."""
        return sim.values["fluid.viscosity"] if any(isinstance(e, cls) for e in sim.absorbed) else 0.0

    def max_dt(self) -> float:
        """Explicit viscosity is stable for dt <= 0.125 h^2 / nu (Morris et al. 1997, eq. 36), with h the
        smoothing length (the particle spacing here); beyond it the term pumps energy in."""
        nu = self.sim.values["fluid.viscosity"]
        return 0.125 * self.sim.spacing ** 2 / nu if nu > 0.0 else math.inf

    def accelerate(self) -> None:
        sim = self.sim
        nu = sim.values["fluid.viscosity"]
        if nu == 0.0:
            return
        a, nl = sim.pool.arrays, sim.neighbours
        _laplacian_viscosity(a["position"], a["velocity"], a["mass"], a["density"], sim.pool.n, nl.nbr, nl.count,
                             sim.support, nu, a["acceleration"])
        sim.count(self.name)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _artificial_viscosity(pos, vel, mass, density, n, nbr, nbr_count, h, kind, alpha, c0, hs,
                          bpos, bpsi, wnbr, wnbr_count, wall_alpha, acc):
    """Monaghan (1992) eq. 4.1 with beta = 0: a_i -= sum_j m_j Pi_ij grad W_ij,
    Pi_ij = -alpha c0 mu_ij / rho_ij for approaching pairs, mu_ij = hs v_ij.x_ij / (r^2 + 0.01 hs^2);
    and the same with the walls (at rest, psi_b for m_j, rho_i for rho_ij) at ``wall_alpha``."""
    eps = 0.01 * hs * hs
    for i in prange(n):
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(nbr_count[i]):
            j = slot(nbr[i, k])
            d0 = xi - pos[j, 0]
            d1 = yi - pos[j, 1]
            d2 = zi - pos[j, 2]
            vx = (vel[i, 0] - vel[j, 0]) * d0 + (vel[i, 1] - vel[j, 1]) * d1 + (vel[i, 2] - vel[j, 2]) * d2
            if vx < 0.0:
                r2 = d0 * d0 + d1 * d1 + d2 * d2
                mu = hs * vx / (r2 + eps)
                rho = 0.5 * (density[i] + density[j])
                f = mass[j] * (-alpha * c0 * mu / rho) * kernel_grad_factor(math.sqrt(r2), h, kind)
                ax -= f * d0
                ay -= f * d1
                az -= f * d2
        if wall_alpha > 0.0:
            for k in range(wnbr_count[i]):
                j = slot(wnbr[i, k])
                d0 = xi - bpos[j, 0]
                d1 = yi - bpos[j, 1]
                d2 = zi - bpos[j, 2]
                vx = vel[i, 0] * d0 + vel[i, 1] * d1 + vel[i, 2] * d2
                if vx < 0.0:
                    r2 = d0 * d0 + d1 * d1 + d2 * d2
                    mu = hs * vx / (r2 + eps)
                    f = bpsi[j] * (-wall_alpha * c0 * mu / density[i]) * kernel_grad_factor(math.sqrt(r2), h, kind)
                    ax -= f * d0
                    ay -= f * d1
                    az -= f * d2
        acc[i, 0] += ax
        acc[i, 1] += ay
        acc[i, 2] += az


class ArtificialViscosity(Effect):
    """Monaghan's artificial viscosity: damps approaching pairs only; the usual WCSPH stabiliser
    (alpha ~ 0.01-0.1). Uses the solver's ``damping_sound_speed``.

    It acts on fluid-wall pairs too, at ``alpha x walls`` (as DualSPHysics' ViscoBoundFactor, default 1
    there as here): the wall pressure is mirrored from the fluid particle (solvers/wcsph.py), which
    supports water at rest with the right force but is not the gradient of any energy, so it pumps
    energy into motion relative to the wall. Fluid-fluid damping alone did not hold that: the 0.05 m tank
    at alpha 0.5 burst to 0.63 m/s at t = 11 s (0.31 m/s after 15 s); with the wall pairs damped too it
    stays under 0.031 m/s after the first second (0.012 m/s after 15 s). The price is a drag on fluid
    sliding along a wall (approaching pairs ahead of it); ``walls`` 0 gives free-slip walls."""

    name = "artificial_viscosity"
    needs_neighbours = True
    SETTINGS = (Setting("artificial_viscosity.alpha", "float", 0.05, "Monaghan alpha (dimensionless)",
                        minimum=0.0, maximum=10.0),
                Setting("artificial_viscosity.walls", "float", 1.0,
                        "factor on alpha for fluid-wall pairs (0: free-slip walls)", minimum=0.0, maximum=10.0))

    def accelerate(self) -> None:
        sim = self.sim
        alpha = sim.values["artificial_viscosity.alpha"]
        c0 = sim.solver.damping_sound_speed()
        if alpha == 0.0 or c0 == 0.0:
            return
        a, nl, b = sim.pool.arrays, sim.neighbours, sim.walls
        _artificial_viscosity(a["position"], a["velocity"], a["mass"], a["density"], sim.pool.n, nl.nbr,
                              nl.count, sim.support, sim.kernel, alpha, c0, 0.5 * sim.support,
                              b.position, b.psi, nl.wall_nbr, nl.wall_count,
                              alpha * sim.values["artificial_viscosity.walls"], a["acceleration"])
        sim.count(self.name)


# ------------------------------------------------------------------------------------------ floor
@njit(cache=True, parallel=True)
def _floor(pos, vel, n, height, restitution, friction):
    if n < LIGHT_PARALLEL_MIN:
        for i in range(n):
            _floor_row(pos, vel, i, height, restitution, friction)
    else:
        for i in prange(n):
            _floor_row(pos, vel, i, height, restitution, friction)


@njit(cache=True, inline="always")
def _floor_row(pos, vel, i, height, restitution, friction):
    if pos[i, 2] < height:
        pos[i, 2] = height
        if vel[i, 2] < 0.0:
            vel[i, 2] = -restitution * vel[i, 2]
            vel[i, 0] *= 1.0 - friction
            vel[i, 1] *= 1.0 - friction


class Floor(Effect):
    """A plane z = height that particles bounce on (restitution) and slide on (friction); no
    neighbours, so ballistic spray scenes need no boundary particles."""

    name = "floor"
    SETTINGS = (
        Setting("floor.height", "float", 0.0, "height of the floor plane", unit="m", minimum=-1e4, maximum=1e4),
        Setting("floor.restitution", "float", 0.0, "normal velocity kept after a bounce (0..1)",
                minimum=0.0, maximum=1.0),
        Setting("floor.friction", "float", 1.0, "tangential velocity lost at a bounce (0..1)",
                minimum=0.0, maximum=1.0),
    )

    def after_integration(self, dt: float) -> None:
        sim, v = self.sim, self.sim.values
        a = sim.pool.arrays
        _floor(a["position"], a["velocity"], sim.pool.n, v["floor.height"], v["floor.restitution"],
               v["floor.friction"])
        sim.count(self.name)


#: scene name of an effect -> class
EFFECTS: dict[str, type[Effect]] = {cls.name: cls for cls in (Gravity, Viscosity, ArtificialViscosity, Floor)}
