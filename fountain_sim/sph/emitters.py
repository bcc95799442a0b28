"""The fountain nozzle, as the report built it (its sec. 2.3 and 2.5), and better.

Particles leave one point one after another. Each emitted particle takes the next launch speed
from ``emitter.speeds`` (the report's storeys, 4 and 7 m/s) and the next angle a (advancing by
``angle_step`` rad, wrapped to [0, 2 pi)); its velocity is
``(spread cos a + jitter u1, spread sin a + jitter u2, speed)`` with u uniform in [-1, 1].
(The report drew its jitter ``h/8 * rand`` from [0, 1], which biases the jet sideways; we centre it.)

Rate: ``emitter.rate`` particles per second, or the report's ``generation_step`` (one particle
every that many steps) when it is > 0. Particles due within one step leave at evenly spread
instants of that step, so each starts where it would be had it left at its instant.

No-overlap rule (the report's "explosive aspect"): a particle is placed only if no particle lies
within ``clearance x spacing`` of its start point and, where the scene computes summation density,
only if placing it makes neither its own density nor any neighbour's exceed the rest density;
otherwise that emission waits for a later step (at most about one step of backlog is kept, so a
blocked nozzle never bursts). ``clearance`` 0 turns the rule off.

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
from .state import EMITTED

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
def _within(pos, near, count, first_new, n, px, py, pz, radius):
    """Whether any of the rows near[:count] and first_new..n-1 (this step's placements) lies closer
    than ``radius`` to the point (compiled: in numpy this check took a third of the fountain's
    emission stage)."""
    r2 = radius * radius
    for k in range(count + n - first_new):
        i = near[k] if k < count else first_new + k - count
        if (pos[i, 0] - px) ** 2 + (pos[i, 1] - py) ** 2 + (pos[i, 2] - pz) ** 2 < r2:
            return True
    return False


@njit(cache=True)
def _place_density(cpos, crho, cmass, nc, wpos, wpsi, wrows, nw, px, py, pz, m, h, kind, limit, cw):
    """Summation density [kg/m^3] a particle of mass ``m`` [kg] placed at p would have (itself, the
    nc fluid candidates, the nw wall rows ``wrows``), or -1 if it or any candidate (whose density is
    ``crho``) would exceed ``limit``; when it fits, its share is added to ``crho``. ``cw``: scratch for
    the candidates' kernel values."""
    rho = m * kernel_w(0.0, h, kind)
    for k in range(nc):
        w = kernel_w(math.sqrt((cpos[k, 0] - px) ** 2 + (cpos[k, 1] - py) ** 2 + (cpos[k, 2] - pz) ** 2), h, kind)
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
        self._crho = np.zeros(2 * self.MAX_NEAR)
        self._cmass = np.zeros(2 * self.MAX_NEAR)
        self._cw = np.zeros(2 * self.MAX_NEAR)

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
        """Place the particles due in this step of ``dt`` [s]; returns how many were placed."""
        sim, v = self.sim, self.sim.values
        if not v["emitter.enabled"]:
            return 0
        due = min(self.due(dt), v["particles.max_count"] - sim.pool.n)
        if due <= 0:
            return 0
        speeds = v["emitter.speeds"]
        px, py, pz = v["emitter.position"]
        spread, jitter = v["emitter.spread"], v["emitter.jitter"]
        clearance = v["emitter.clearance"] * sim.spacing
        st = sim.pool
        travel = dt * (max(speeds) + spread + jitter)
        dense = clearance > 0.0 and sim.uses_grid  # the density half of the rule
        reach = max(clearance, sim.support if dense else 0.0) + travel
        count = _near(st.arrays["position"], st.n, px, py, pz, reach, self._near)
        nc = nw = 0
        if dense:
            if count == self.MAX_NEAR:  # that many within two spacings: far denser than rest
                return 0
            a = st.arrays
            rows = self._near[:count]
            self._cpos[:count] = a["position"][rows]
            self._crho[:count] = a["density"][rows]  # of the step's start: the jet moved < 1 % of a spacing
            self._cmass[:count] = a["mass"][rows]
            nc = count
            walls = sim.walls
            nw = _near(walls.position, walls.n, px, py, pz, sim.support + travel, self._near_wall)
        placed = 0
        for k in range(due):
            a = self.angle
            u = sim.rng.uniform(-1.0, 1.0, 2)
            vel = (spread * math.cos(a) + jitter * u[0], spread * math.sin(a) + jitter * u[1], speeds[self.storey])
            lead = dt * (due - 1 - k) / due  # time it has been out of the nozzle at the step's end
            p = (px + vel[0] * lead, py + vel[1] * lead, pz + vel[2] * lead)
            if clearance > 0.0 and self._blocked(p, clearance, count, placed):
                break
            if dense:
                rho = -1.0 if nc == self._crho.size else _place_density(
                    self._cpos, self._crho, self._cmass, nc, sim.walls.position, sim.walls.psi, self._near_wall, nw,
                    p[0], p[1], p[2], sim.particle_mass, sim.support, sim.kernel, v["fluid.rest_density"], self._cw)
                if rho < 0.0:
                    break
                self._cpos[nc], self._crho[nc], self._cmass[nc] = p, rho, sim.particle_mass
                nc += 1
            st.append(p, vel, sim.particle_mass, EMITTED)
            placed += 1
            self.storey = (self.storey + 1) % len(speeds)
            self.angle = math.fmod(self.angle + v["emitter.angle_step"], 2.0 * math.pi)
        if v["emitter.generation_step"] == 0:
            self.backlog -= placed
        sim.emitted += placed
        return placed

    def _blocked(self, p, clearance: float, count: int, placed: int) -> bool:
        n = self.sim.pool.n
        return _within(self.sim.pool.arrays["position"], self._near, count, n - placed, n, p[0], p[1], p[2],
                       clearance)
