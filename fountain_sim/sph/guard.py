"""Step guard: never publish a blown-up state.

After each step the guard scans the particles once (numba) for three signs of a blow-up:
a non-finite position or velocity, a speed beyond ``speed_factor`` times the fastest speed the scene
can produce honestly (see ``reference_speed``), and a compression rho/rho0 - 1 beyond
``density_bound``. On one it rolls the step back and retries at half the failed dt, at most
``max_retries`` times before a step from beyond the failed state passes; the dt that worked is held
until then, and then grows back by ``regrow`` per good step. A compression is found one step late
(the density a step computes is that of the state it starts from), so it rolls back two steps: the
one that compressed the fluid is the one retried. If no retry helps, the simulation pauses (steps
do nothing, the last good state stays published) and ``paused_reason`` says why.

A snapshot holds the particle state and the scalar state of the simulation, its solver, effects
and emitter, and the random generator, so a rolled-back step is re-taken exactly as a first try
would have been. The guard's snapshots copy no particle rows when the step reorders the pool by grid
cell (every step that uses the grid does so first): they pin the pool's current buffer set, which
the reorder leaves as it was (state.py), and a rollback switches back to it. A step without the grid
(a ballistic spray) writes the current set itself, so there they copy the alive rows, into buffers
kept between steps. Measured on the 32k peer dam break at 2 threads: the copy took 0.3-0.6 ms of a
12-35 ms step.
"""
from __future__ import annotations

import logging
import math
from collections import deque
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

if TYPE_CHECKING:  # pragma: no cover
    from .simulation import Simulation

log = logging.getLogger(__name__)

#: Simulation attributes a step changes (besides the particle pool, the components and the rng)
SIM_COUNTERS = ("time", "step_index", "dt", "emitted", "recycled", "clamp_count", "wall_collisions")


@njit(cache=True)
def scan_state(pos, vel, density, n, rest_density, check_density):
    """One pass over the first n particles: (first row with a non-finite position or velocity, or -1;
    largest speed^2 [m^2/s^2]; largest compression rho/rho0 - 1 and its row)."""
    bad = -1
    speed2 = 0.0
    compression = 0.0
    worst = -1
    for i in range(n):
        s = 0.0
        for a in range(3):
            if not (math.isfinite(pos[i, a]) and math.isfinite(vel[i, a])):
                if bad < 0:
                    bad = i
            s += vel[i, a] * vel[i, a]
        if s > speed2:
            speed2 = s
        if check_density:
            e = density[i] / rest_density - 1.0
            if not math.isfinite(e):
                if bad < 0:
                    bad = i
            elif e > compression:
                compression = e
                worst = i
    return bad, speed2, compression, worst


class Snapshot:
    """The state before one step: pool rows in reusable buffers (or, ``pinned``, the pool's buffer set
    itself), counters, component scalars, rng."""

    def __init__(self, pinned: bool = False):
        self.valid = False
        #: pin the pool's buffer set instead of copying rows, where the step reorders the pool first
        self.pinned = pinned
        #: (pool, buffer set) this snapshot pins, or None
        self.pin: tuple | None = None
        self.buffers: dict[str, np.ndarray] = {}
        self.n = 0
        self.next_id = 0
        self.free_ids: list[int] = []
        self.counters: dict = {}
        self.calls: dict = {}
        self.components: list[dict] = []
        self.rng_state: dict = {}

    def save(self, sim: "Simulation") -> None:
        pool = sim.pool
        n = pool.n
        self.release()
        if self.pinned and sim.uses_grid:
            self.pin = (pool, pool.pin())
        else:
            for name, a in pool.arrays.items():
                buf = self.buffers.get(name)
                if buf is None or buf.shape[0] < n:
                    buf = self.buffers[name] = np.empty((max(n, 1),) + a.shape[1:], dtype=a.dtype)
                np.copyto(buf[:n], a[:n])
        self.n, self.next_id, self.free_ids = n, pool.next_id, list(pool.free_ids)
        self.counters = {k: getattr(sim, k) for k in SIM_COUNTERS}
        self.calls = dict(sim.calls)
        # the attributes as they are (a shallow copy: five of them cost 2 us, where keeping only the numbers
        # took 22); a restore takes back the plain numbers among them (``_scalars``)
        self.components = [dict(vars(c)) for c in _components(sim)]
        self.rng_state = sim.rng.bit_generator.state
        self.valid = True

    def release(self) -> None:
        """Unpin the pool's buffer set (a pinned snapshot keeps it from reuse until then)."""
        if self.pin is not None:
            pool, index = self.pin
            pool.unpin(index)
            self.pin = None

    def restore(self, sim: "Simulation") -> None:
        pool = sim.pool
        n = self.n
        if self.pin is not None:
            assert self.pin[0] is pool, "a pinned snapshot restores into the pool it pinned"
            pool.activate(self.pin[1])  # a field the step registered is zero there: as new as it was then
        else:
            for name, a in pool.arrays.items():
                if name in self.buffers:
                    np.copyto(a[:n], self.buffers[name][:n])
                else:  # a field the step registered: as new as it was then
                    a[:n] = 0
        pool.n, pool.next_id, pool.free_ids = n, self.next_id, deque(self.free_ids)
        for k, v in self.counters.items():
            setattr(sim, k, v)
        sim.calls = dict(self.calls)
        for component, values in zip(_components(sim), self.components):
            component.__dict__.update(_scalars(values))
        sim.rng.bit_generator.state = self.rng_state


def _components(sim: "Simulation") -> list:
    return [c for c in (sim.solver, *sim.effects, sim.emitter) if c is not None]


def _scalars(attributes: dict) -> dict:
    """The plain numbers among a component's attributes (an emitter's angle and backlog, a solver's
    iteration count): its step-to-step state apart from pool fields."""
    return {k: v for k, v in attributes.items() if isinstance(v, (bool, int, float))}


class StepGuard:
    """Runs ``sim.solver.step()`` under the checks and the rollback policy (see the module docstring)."""

    def __init__(self, sim: "Simulation", max_retries: int = 4, speed_factor: float = 3.0,
                 density_bound: float = 1.0, shrink: float = 0.5, regrow: float = 1.5):
        self.sim = sim
        self.max_retries = int(max_retries)
        self.speed_factor = float(speed_factor)
        self.density_bound = float(density_bound)
        self.shrink = float(shrink)
        self.regrow = float(regrow)
        self.rollbacks = 0
        self.paused_reason: str | None = None
        self.last_problem: str | None = None
        self._dt_cap = math.inf
        self._strikes = 0            # rollbacks since a step from beyond the last failed state passed
        self._trouble_time = -math.inf  # time [s] of the latest state that failed a check
        self._before = Snapshot(pinned=True)   # state before the step being taken
        self._earlier = Snapshot(pinned=True)  # state before the step before it

    # ------------------------------------------------------------------ checks
    def reference_speed(self) -> float:
        """The fastest speed the scene can produce without a blow-up [m/s]: the largest of the speed of
        sound, launch speed plus the free fall across the domain's diagonal, and the speed that crosses
        one spacing in dt_max (the scale the time step is sized for; it keeps the bound > 0 for an
        incompressible solver without gravity or emitter)."""
        sim, v = self.sim, self.sim.values
        g = v.get("gravity", (0.0, 0.0, 0.0))
        fall = math.sqrt(2.0 * math.sqrt(sum(x * x for x in g)) * float(np.linalg.norm(sim.hi - sim.lo)))
        launch = 0.0
        if sim.emitter is not None:
            launch = max(v["emitter.speeds"]) + v["emitter.spread"] + v["emitter.jitter"]
        return max(sim.solver.sound_speed(), launch + fall, sim.spacing / v["time.dt_max"])

    def problem(self) -> tuple[str, str] | None:
        """(kind, message) of the first sign of a blow-up in the current state, else None."""
        sim = self.sim
        a, n = sim.pool.arrays, sim.pool.n
        rho0 = sim.values["fluid.rest_density"]
        bad, speed2, compression, worst = scan_state(a["position"], a["velocity"], a["density"], n, rho0,
                                                     sim.uses_grid)
        if bad >= 0:
            return "finite", f"particle id {int(a['id'][bad])} has a non-finite position, velocity or density"
        speed = math.sqrt(speed2)
        # the reference speed is at least spacing / dt_max: only a faster particle needs the rest of it
        if speed > self.speed_factor * sim.spacing / sim.values["time.dt_max"] and \
                speed > (limit := self.speed_factor * self.reference_speed()):
            return "speed", (f"speed {speed:.3g} m/s exceeds {self.speed_factor:g} x "
                             f"{limit / self.speed_factor:.3g} m/s")
        if compression > self.density_bound:
            return "density", (f"density error {compression:.3g} (particle id {int(a['id'][worst])}) "
                               f"exceeds {self.density_bound:g}")
        return None

    # ------------------------------------------------------------------ the guarded step
    def step(self) -> float:
        """One solver step that passed the checks; returns its dt [s], or 0.0 while paused.

        After a two-step rollback the step returned is the re-taken previous one: the counters were
        restored to before it, so the caller's ``time += dt`` stays consistent.
        """
        if self.paused_reason is not None:
            return 0.0
        sim = self.sim
        self._before, self._earlier = self._earlier, self._before
        with sim.timed("guard"):
            self._before.save(sim)
        outer_limit = sim._dt_limit
        failed_dt = math.inf
        first_try = True
        try:
            while True:
                sim._dt_limit = min(outer_limit, self._dt_cap, self.shrink * failed_dt)
                dt = sim.solver.step()
                if self._before.pin is not None and sim.pool.current_set == self._before.pin[1]:
                    raise RuntimeError(f"{sim.solver.name} step did not reorder the pool before writing it: "
                                       "the guard's pinned snapshot is lost")
                with sim.timed("guard"):
                    found = self.problem()
                if found is None:
                    if not first_try:
                        self._dt_cap = dt  # hold the step that worked ...
                    elif self._before.counters["time"] > self._trouble_time:
                        self._strikes = 0  # ... until past the state that failed, then let it grow back
                        self._dt_cap *= self.regrow
                    if self._dt_cap > sim.values["time.dt_max"]:
                        self._dt_cap = math.inf
                    return dt
                kind, message = found
                first_try = False
                self.last_problem = message
                self.rollbacks += 1
                sim.rollbacks = self.rollbacks
                self._strikes += 1
                if self._strikes > self.max_retries:
                    return self._pause()
                start = self._before.counters["time"]
                # a compression is that of the state the step started from; the rest, of where it ended
                self._trouble_time = max(self._trouble_time, start if kind == "density" else start + dt)
                if kind == "density" and self._earlier.valid:
                    # the previous step made this compression: go back to before it and re-take it
                    failed_dt = start - self._earlier.counters["time"]
                    self._before, self._earlier = self._earlier, self._before
                    self._earlier.valid = False
                    what = "two steps"
                else:
                    failed_dt = dt
                    what = "the step"
                self._before.restore(sim)
                log.warning("step %d (t=%.6g s): %s; rolled back %s, retrying at dt <= %.3g s",
                            sim.step_index, sim.time, message, what, self.shrink * failed_dt)
        finally:
            sim._dt_limit = outer_limit

    def _pause(self) -> float:
        """Give up: back to the last state that passed the checks, and stop stepping."""
        sim = self.sim
        self._before.restore(sim)
        self._before.valid = self._earlier.valid = False
        self.paused_reason = (f"paused at t={sim.time:.6g} s, step {sim.step_index}: {self.last_problem}, "
                              f"still after {self.max_retries} retries at smaller time steps")
        log.warning("simulation %s", self.paused_reason)
        return 0.0

    def resume(self) -> None:
        """Clear a pause (after the user changed what made the step fail)."""
        self.paused_reason = None
        self._dt_cap = math.inf
        self._strikes = 0
        self._trouble_time = -math.inf

    def stats(self) -> dict:
        return {"rollbacks": self.rollbacks, "paused": self.paused_reason is not None,
                "paused_reason": self.paused_reason, "last_guard_problem": self.last_problem}
