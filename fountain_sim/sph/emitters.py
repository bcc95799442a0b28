"""The fountain nozzle, as the report built it (its sec. 2.3 and 2.5), and better.

Particles leave one point one after another. Each emitted particle takes the next launch speed
from ``emitter.speeds`` (the report's storeys, 4 and 7 m/s) and the next angle a (advancing by
``angle_step`` rad, wrapped to [0, 2 pi)); its velocity is
``(spread cos a + jitter u1, spread sin a + jitter u2, speed)`` with u uniform in [-1, 1].
(The report drew its jitter ``h/8 * rand`` from [0, 1], which biases the jet sideways; we centre it.)

Rate: ``emitter.rate`` particles per second, or the report's ``generation_step`` (one particle
every that many steps) when it is > 0. A particle leaves at the instant it falls due (when the
backlog passes it) and starts where it would be had it left then, so the jet is the same at any step.

No-overlap rule (the report's "explosive aspect"): a particle is placed only if no particle lay
within ``clearance x spacing`` of the nozzle at the instant it left and, where the scene computes
summation density, only if it makes neither its own density nor any neighbour's exceed the rest
density then; otherwise that emission waits for a later step (at most about one step of backlog is
kept, so a blocked nozzle never bursts). ``clearance`` 0 turns the rule off. The others are taken back
along their velocities to that instant: judged at the step's end, a 7 m/s particle that left 3.3 ms
behind a 4 m/s one (the fountain's 300 a second) has come within half a spacing of it once it left
more than 0.3 ms before the step's end, so at the 1.4-2.9 ms steps of DFSPH or a larger CFL the rule
refused one particle in seven to one in four (the fountain emitted 278 and 232 a second of its 300),
where at WCSPH's 0.37 ms it refused none.

The density half is what keeps the placement from storing elastic energy: the pressure clamp lets the
fast storey pass through the slow one, so the jet carries clumps of near-coincident particles just
under rest density, and a particle put half a spacing from one compressed it. Measured on the
fountain at 0.05 m spacing with stiffness x100: one placement stored 10 J of elastic energy (the
whole jet had 34 J of kinetic energy; with the nozzle at 0.4 m, 159 J against 52 J), released within
a few steps as fireworks; a smaller step does not help (at CFL 0.1 it still broke the energy budget).
A clearance of one spacing avoids it too, but throttles the default fountain from 299 to 195
particles in its first second; the density check leaves it at 299.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from ..settings import Setting
from .kernels import kernel_w
from .state import EMITTED, init_row

if TYPE_CHECKING:  # pragma: no cover
    from .simulation import Simulation


@njit(cache=True)
def _near(pos, n, px, py, pz, radius, out):
    """Rows within ``radius`` of a point (at most out.size of them); returns the count."""
    r2 = radius * radius
    count = 0
    for i in range(n):
        d0 = pos[i, 0] - px
        d1 = pos[i, 1] - py
        d2 = pos[i, 2] - pz
        if d0 * d0 + d1 * d1 + d2 * d2 < r2 and count < out.shape[0]:
            out[count] = i
            count += 1
    return count


@njit(cache=True)
def _within(pos, vel, near, count, first_new, n, px, py, pz, radius, lead):
    """Whether any of the rows near[:count] and first_new..n-1 (this step's placements) lay closer
    than ``radius`` to the point ``lead`` [s] ago, each taken back along its velocity (compiled: in
    numpy this check took a third of the fountain's emission stage)."""
    r2 = radius * radius
    for k in range(count + n - first_new):
        i = near[k] if k < count else first_new + k - count
        d0 = pos[i, 0] - lead * vel[i, 0] - px
        d1 = pos[i, 1] - lead * vel[i, 1] - py
        d2 = pos[i, 2] - lead * vel[i, 2] - pz
        if d0 * d0 + d1 * d1 + d2 * d2 < r2:
            return True
    return False


@njit(cache=True)
def _place_density(cpos, cvel, crho, cmass, nc, wpos, wpsi, wrows, nw, px, py, pz, lead, m, h, kind, limit, cw):
    """Summation density [kg/m^3] a particle of mass ``m`` [kg] leaving p ``lead`` [s] ago had then
    (itself, the nc fluid candidates taken back along their velocities ``cvel``, the nw wall rows
    ``wrows``), or -1 if it or any candidate (whose density is ``crho``) would exceed ``limit``; when
    it fits, its share is added to ``crho``. ``cw``: scratch for the candidates' kernel values."""
    rho = m * kernel_w(0.0, h, kind)
    for k in range(nc):
        d0 = cpos[k, 0] - lead * cvel[k, 0] - px
        d1 = cpos[k, 1] - lead * cvel[k, 1] - py
        d2 = cpos[k, 2] - lead * cvel[k, 2] - pz
        w = kernel_w(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h, kind)
        cw[k] = w
        if w > 0.0:
            if crho[k] + m * w > limit:
                return -1.0
            rho += cmass[k] * w
    for k in range(nw):
        b = wrows[k]
        rho += wpsi[b] * kernel_w(math.sqrt((wpos[b, 0] - px) ** 2 + (wpos[b, 1] - py) ** 2 + (wpos[b, 2] - pz) ** 2),
                                  h, kind)
    if rho > limit:
        return -1.0
    for k in range(nc):
        crho[k] += m * cw[k]
    return rho


#: the wall arguments of ``_emit_due`` in a scene without walls (no neighbour grid)
_NO_WALLS = (np.zeros((0, 3)), np.zeros(0), 0)


@njit(cache=True)
def _emit_due(due, draws, ids, reused, next_id, n, pos, vel, density, mass, pid, pkind, rows, real, ints, bytes_,
              wpos, wpsi, wn, near, near_wall, cpos, cvel, crho, cmass, cw, px, py, pz, speeds, storey, angle,
              angle_step, spread, jitter, rate, backlog, dt, clearance, dense, m, h, kind, rho0):
    """Place up to ``due`` particles at rows n, n + 1, ... of the pool (``FountainEmitter.emit``, by the module
    docstring's rules) and return (placed, tried, storey, angle): the particles placed, those tried (the
    placed ones and the one the no-overlap rule held back, where it stopped), and the emitter's next
    storey and angle. Particle k takes the uniform draws -1 + 2 draws[2k] and -1 + 2 draws[2k + 1] (what
    ``rng.uniform(-1, 1)`` makes of the same doubles), the id ids[k] for k < ``reused`` and then
    next_id, next_id + 1, ..., and 0 in every other field (``state.init_row``). It starts where it would
    be had it left ``lead`` [s] before the step's end, when the backlog passed k + 1 (at most dt: one
    held back by the no-overlap rule leaves in this step; 0 under the report's generation_step, ``rate``
    0)."""
    travel = dt * (speeds.max() + spread + jitter)
    reach = max(clearance, h if dense else 0.0) + travel
    count = _near(pos, n, px, py, pz, reach, near)
    nc = 0
    nw = 0
    if dense:
        if count == near.size:  # that many within two spacings: far denser than rest
            return 0, 0, storey, angle
        for k in range(count):
            r = near[k]
            for c in range(3):
                cpos[k, c] = pos[r, c]
                cvel[k, c] = vel[r, c]
            crho[k] = density[r]  # of the step's start: the jet moved < 1 % of a spacing
            cmass[k] = mass[r]
        nc = count
        nw = _near(wpos, wn, px, py, pz, h + travel, near_wall)
    placed = 0
    for k in range(due):
        vx = spread * math.cos(angle) + jitter * (-1.0 + 2.0 * draws[2 * k])
        vy = spread * math.sin(angle) + jitter * (-1.0 + 2.0 * draws[2 * k + 1])
        vz = speeds[storey]
        lead = min(max((backlog - (k + 1)) / rate, 0.0), dt) if rate > 0.0 else 0.0
        x, y, z = px + vx * lead, py + vy * lead, pz + vz * lead
        if clearance > 0.0 and _within(pos, vel, near, count, n, n + placed, px, py, pz, clearance, lead):
            return placed, k + 1, storey, angle
        if dense:
            rho = -1.0 if nc == crho.size else _place_density(cpos, cvel, crho, cmass, nc, wpos, wpsi, near_wall, nw,
                                                               px, py, pz, lead, m, h, kind, rho0, cw)
            if rho < 0.0:
                return placed, k + 1, storey, angle
            cpos[nc, 0], cpos[nc, 1], cpos[nc, 2] = x, y, z
            cvel[nc, 0], cvel[nc, 1], cvel[nc, 2] = vx, vy, vz
            crho[nc] = rho
            cmass[nc] = m
            nc += 1
        init_row(n + placed, rows, real, ints, bytes_, pos, vel, mass, pid, pkind, x, y, z, vx, vy, vz, m,
                 ids[placed] if placed < reused else next_id + placed - reused, EMITTED)
        placed += 1
        storey = (storey + 1) % speeds.size
        angle = np.fmod(angle + angle_step, 2.0 * math.pi)
    return placed, due, storey, angle


class FountainEmitter:
    name = "emitter"
    SETTINGS = (
        Setting("emitter.enabled", "bool", True, "emit particles"),
        Setting("emitter.position", "float[]", [0.0, 0.0, 0.5], "nozzle point", unit="m",
                minimum=-1e4, maximum=1e4, length=3),
        Setting("emitter.speeds", "float[]", [4.0, 7.0], "launch speeds, one per storey, cycled per particle",
                unit="m/s", minimum=0.0, maximum=200.0, min_length=1),
        Setting("emitter.angle_step", "float", 10.0, "angle advance per emitted particle", unit="rad",
                minimum=0.0, maximum=1000.0),
        Setting("emitter.spread", "float", 0.02, "horizontal launch speed", unit="m/s", minimum=0.0, maximum=200.0),
        Setting("emitter.jitter", "float", 0.00625, "random horizontal speed amplitude", unit="m/s",
                minimum=0.0, maximum=100.0),
        Setting("emitter.rate", "float", 200.0, "emission rate (when generation_step is 0)", unit="1/s",
                minimum=0.0, maximum=1e6),
        Setting("emitter.generation_step", "int", 0,
                "the report's rule: one particle every this many steps (0: use emitter.rate)",
                minimum=0, maximum=1000000),
        Setting("emitter.clearance", "float", 0.5,
                "no particle is placed closer than this many particle spacings to another, nor where it would "
                "compress the fluid past rest density (0: no such rule)",
                minimum=0.0, maximum=4.0),
    )
    MAX_NEAR = 256

    def __init__(self, sim: "Simulation"):
        self.sim = sim
        self.storey = 0
        self.angle = 0.0
        self.backlog = 0.0  # particles due but not yet placed
        self._near = np.zeros(self.MAX_NEAR, dtype=np.int64)
        self._near_wall = np.zeros(self.MAX_NEAR, dtype=np.int64)
        # fluid candidates of the density check (near rows, then this step's placements)
        self._cpos = np.zeros((2 * self.MAX_NEAR, 3))
        self._cvel = np.zeros((2 * self.MAX_NEAR, 3))
        self._crho = np.zeros(2 * self.MAX_NEAR)
        self._cmass = np.zeros(2 * self.MAX_NEAR)
        self._cw = np.zeros(2 * self.MAX_NEAR)
        self._ids = np.zeros(4, dtype=np.int64)  # the ids of the particles due in a step

    def on_change(self, key: str, value) -> None:
        if key == "emitter.speeds":
            self.storey %= len(value)

    def due(self, dt: float) -> int:
        v = self.sim.values
        step = v["emitter.generation_step"]
        if step > 0:
            return 1 if self.sim.step_index % step == 0 else 0
        self.backlog = min(self.backlog + v["emitter.rate"] * dt, 1.0 + v["emitter.rate"] * dt)
        return int(self.backlog)

    def emit(self, dt: float) -> int:
        """Place the particles due in this step of ``dt`` [s]; returns how many were placed.

        One compiled call (``_emit_due``) finds the nozzle's neighbourhood, judges each particle due by
        the no-overlap rule and writes the placed ones into the pool; here are only the settings, the
        random draws and the free ids: the same draws in the same order as one ``rng.uniform(-1, 1, 2)``
        per particle tried (those drawn for particles not tried are given back), so a run is the one
        the emitter's Python loop made, to the bit. That loop cost the 1,928-particle fountain's emission
        stage about a third of its time: its numpy calls, after the step's kernels, took several times
        what they take alone (docs/speed.md, *Twenty-fifth session*)."""
        sim, v = self.sim, self.sim.values
        if not v["emitter.enabled"]:
            return 0
        st = sim.pool
        due = min(self.due(dt), v["particles.max_count"] - st.n, st.capacity - st.n)
        if due <= 0:
            return 0
        clearance = v["emitter.clearance"] * sim.spacing
        generation = v["emitter.generation_step"]
        rng = sim.rng
        draws = rng.random(2 * due)
        free = st.free_ids
        reused = min(due, len(free))
        if self._ids.size < reused:
            self._ids = np.empty(2 * reused, dtype=np.int64)
        ids = self._ids
        for k in range(reused):
            ids[k] = free[k]
        a = st.arrays
        groups = st.field_groups()
        wpos, wpsi, wn = _NO_WALLS if sim.walls is None else (sim.walls.position, sim.walls.psi, sim.walls.n)
        px, py, pz = v["emitter.position"]
        placed, tried, self.storey, self.angle = _emit_due(
            due, draws, ids, reused, st.next_id, st.n, a["position"], a["velocity"], a["density"], a["mass"], a["id"],
            a["kind"], *groups, wpos, wpsi, wn, self._near, self._near_wall, self._cpos, self._cvel, self._crho,
            self._cmass, self._cw, px, py, pz, np.asarray(v["emitter.speeds"], dtype=np.float64), self.storey,
            self.angle, v["emitter.angle_step"], v["emitter.spread"], v["emitter.jitter"],
            v["emitter.rate"] if generation == 0 else 0.0, self.backlog, dt, clearance,
            clearance > 0.0 and sim.uses_grid, sim.particle_mass, sim.support, sim.kernel, v["fluid.rest_density"])
        if tried < due and hasattr(rng.bit_generator, "advance"):  # give back the untried ones' draws
            rng.bit_generator.advance(2 ** 128 - 2 * (due - tried))  # PCG64: back by that many (period 2^128)
        for _ in range(min(placed, reused)):
            free.popleft()
        st.next_id += max(placed - reused, 0)
        for name in st.ungrouped_fields():
            a[name][st.n:st.n + placed] = 0
        st.n += placed
        if generation == 0:
            self.backlog -= placed
        sim.emitted += placed
        return placed
