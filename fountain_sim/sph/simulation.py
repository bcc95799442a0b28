"""The simulation: assembles the step once from the scene's solver and effects, chooses the time
step, and exposes state, stats and live settings.

Stages a solver's ``step`` calls, each timed into ``stats()['stage_s']``:
grid (sort by cell and reorder), density, forces (effects), timestep (``choose_dt``: the CFL speeds,
with ``time.step_speed: closing`` its pair passes), pressure, integration, boundary (effect collisions
and the domain clamp), emission (recycling and the emitter); and around them guard (the step guard's
snapshot and checks, guard.py). A stage the scene does not need does nothing and is not timed.
"""
from __future__ import annotations

import math
import time
from contextlib import contextmanager, nullcontext
from typing import Any

import numba
import numpy as np
from numba import njit, prange

from ..settings import SettingError, SettingGroup
from .boundary import (BoundaryParticles, Lattice, basin_fluid, box_fluid, clamp_to_domain, collide, sample_geometry,
                       wall_layers, wall_surfaces)
from .density import NeighbourLists
from .effects import EFFECTS
from .emitters import FountainEmitter
from .guard import StepGuard
from .grid import UniformGrid, choose_reach, first_x_at_or_after, slab_gap
from .kernels import FASTMATH, KERNELS, LIGHT_PARALLEL_MIN, lattice_density_sum, slot
from .scene import Scene, SceneError
from .solvers import SOLVERS
from .state import BLOCK, ParticleState

#: the force criterion dt <= FORCE_FACTOR sqrt(spacing / max |a|) (Monaghan 1992, sec. 10.3)
FORCE_FACTOR = 0.25

#: the fewest particles whose grid stage (the cell sort and the reorder's gathers: about ten parallel
#: loops that each stream an array or two) runs on more than one thread, on numba's OpenMP layer
#: (``wakeups_are_slow``). Each parallel loop wakes its sleeping workers; below this the gathers take
#: less than the wake-ups. Measured 2026-12-14 on the peer dam break rescaled (``fountain_bench peers``'
#: case, WCSPH, 2 threads, the stage alone): 1.52 -> 0.76 ms at 32,768 particles and 1.90 -> 1.25 ms at
#: 50,653 on one thread, but 2.62 -> 3.19 ms at 97,336 and 5.0 -> 5.9 ms at 195,112. On TBB one and two
#: threads took the same (0.83 / 0.85 ms at 32,768, 2.61 / 2.57 at 97,336).
GRID_PARALLEL_MIN = 75000

#: the fewest particles whose step runs on more than one thread on numba's TBB layer (on OpenMP: the
#: solver's ``parallel_min_particles``). Measured 2026-12-14, 2 threads against 1 on TBB, ms per step:
#: the 488-particle jet 0.106 / 0.072, the DFSPH tank at 125 particles 0.42 / 0.28, at 512 0.73 / 0.77,
#: at 1,728 1.76 / 2.41; the WCSPH tank at 1,000 0.59 / 0.71.
TBB_PARALLEL_MIN = 500

_LAYER: list[str] = []
_NO_COUNT = np.zeros(1, dtype=np.int32)  # the neighbour counts' stand-in where there is no grid


@njit(cache=True, parallel=True)
def _start_threads(a):
    for i in prange(a.shape[0]):
        a[i] = i


def wakeups_are_slow() -> bool:
    """Whether numba runs its parallel loops on its OpenMP layer, whose sleeping workers
    (OMP_WAIT_POLICY=PASSIVE, fountain_sim/__init__.py) take about 60-80 us to wake for each loop; TBB's
    (numba's first choice, installed with fountain_sim) join 7-12 us late (``fountain_bench loops``). Where
    they are slow, small steps and the grid stage run on one thread (``PressureSolver.parallel_min_particles``,
    ``GRID_PARALLEL_MIN``)."""
    if not _LAYER:
        try:
            _LAYER.append(numba.threading_layer())
        except ValueError:  # no parallel loop has run yet: the layer is chosen by the first one
            _start_threads(np.zeros(2))
            _LAYER.append(numba.threading_layer())
    return _LAYER[0] == "omp"


#: ``numba_threads(None)``: a block that leaves the thread count alone, without a generator to start
#: and numba's thread count to read (each step enters one or two)
_THREADS_UNCHANGED = nullcontext()


def numba_threads(count: int | None):
    """Run the block on ``count`` numba threads, restoring the thread count after (None: unchanged)."""
    return _THREADS_UNCHANGED if count is None else _fewer_threads(count)


@contextmanager
def _fewer_threads(count: int):
    most = numba.get_num_threads()
    if count >= most:
        yield
        return
    numba.set_num_threads(count)
    try:
        yield
    finally:
        numba.set_num_threads(most)


@njit(cache=True, inline="always")
def _euler_row(pos, vel, acc, age, i, dt):
    for a in range(3):
        vel[i, a] += dt * acc[i, a]
        pos[i, a] += dt * vel[i, a]
    age[i] += dt


@njit(cache=True, parallel=True)
def _symplectic_euler(pos, vel, acc, age, n, dt):
    """v(t+dt) = v + dt a; x(t+dt) = x + dt v(t+dt): the report's Fig. 8 (serial below
    ``kernels.LIGHT_PARALLEL_MIN`` particles, as every light loop)."""
    if n < LIGHT_PARALLEL_MIN:
        for i in range(n):
            _euler_row(pos, vel, acc, age, i, dt)
    else:
        for i in prange(n):
            _euler_row(pos, vel, acc, age, i, dt)


@njit(cache=True, parallel=True)
def _max_norms(v, a, n, count, wall_count, split):
    """(max |v_i| over particles with a fluid or wall neighbour, max |v_i| over those without, max_i |a_i|)
    over the first n rows, in one loop; ``split`` False: every particle counts as having one
    (``count``, ``wall_count``: this step's neighbour counts, read only when ``split``)."""
    if n < LIGHT_PARALLEL_MIN:
        mv = 0.0
        mi = 0.0
        ma = 0.0
        for i in range(n):
            s, free, acc2 = _norms_row(v, a, i, count, wall_count, split)
            mi = max(mi, s if free else 0.0)
            mv = max(mv, 0.0 if free else s)
            ma = max(ma, acc2)
        return math.sqrt(mv), math.sqrt(mi), math.sqrt(ma)
    pv = 0.0
    pi = 0.0
    pa = 0.0
    for i in prange(n):
        s, free, acc2 = _norms_row(v, a, i, count, wall_count, split)
        pi = max(pi, s if free else 0.0)
        pv = max(pv, 0.0 if free else s)
        pa = max(pa, acc2)
    return math.sqrt(pv), math.sqrt(pi), math.sqrt(pa)


@njit(cache=True, inline="always")
def _norms_row(v, a, i, count, wall_count, split):
    """(|v_i|^2, whether particle i has no fluid or wall neighbour, |a_i|^2) for ``_max_norms``."""
    free = split and count[i] == 0 and wall_count[i] == 0
    return (v[i, 0] * v[i, 0] + v[i, 1] * v[i, 1] + v[i, 2] * v[i, 2], free,
            a[i, 0] * a[i, 0] + a[i, 1] * a[i, 1] + a[i, 2] * a[i, 2])


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _closing_speed(pos, vel, n, nbr, count, bpos, wnbr, wall_count):
    """The fastest speed [m/s] at which a neighbour pair closes in, max(-(v_i - v_j).(x_i - x_j) / r_ij, 0),
    over this step's fluid pairs and each particle's wall neighbours (at rest). A fluid pair is in both
    its particles' rows and closes in at the same speed from either, so row i takes only j > i (the
    pass 119 -> 77-84 us on the 1,928-particle fountain at 1 thread, 77 -> 51-54 at 2); compiled with
    ``kernels.FASTMATH``, whose reassociation vectorises the maxima (without it 218 us); coincident
    particles (r = 0, so no closing) count 0."""
    best = 0.0  # the largest squared closing speed
    for i in prange(n):
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
        row = 0.0
        for k in range(count[i]):
            j = nbr[i, k]
            if j < i:
                continue
            u = slot(j)
            d0, d1, d2 = xi - pos[u, 0], yi - pos[u, 1], zi - pos[u, 2]
            closing = min((ui - vel[u, 0]) * d0 + (vi - vel[u, 1]) * d1 + (wi - vel[u, 2]) * d2, 0.0)
            row = max(row, closing * closing / max(d0 * d0 + d1 * d1 + d2 * d2, 1e-300))
        for k in range(wall_count[i]):
            b = slot(wnbr[i, k])
            d0, d1, d2 = xi - bpos[b, 0], yi - bpos[b, 1], zi - bpos[b, 2]
            closing = min(ui * d0 + vi * d1 + wi * d2, 0.0)
            row = max(row, closing * closing / max(d0 * d0 + d1 * d1 + d2 * d2, 1e-300))
        best = max(best, row)
    return math.sqrt(best)


#: blocks of particles ``_unseen_step`` takes its minimum over apart
_UNSEEN_BLOCKS = 64


@njit(cache=True, parallel=True)
def _unseen_step(pos, vel, n, cell, rows, dims, lo, cell_size, reach, h, d_min, v_cut, far, bpos, brows, dt):
    """The longest step <= dt [s] in which no pair that is not yet a neighbour pair (r >= h) comes closer
    than ``d_min`` [m], on straight paths at this step's velocities, counting the pairs in which a particle
    is faster than ``v_cut`` [m/s] and lies within ``far`` [m] (<= 2 h) of the other (a fluid particle or a
    wall particle, at rest). Pairs of slower particles, and pairs farther apart, are the caller's
    (``Simulation.choose_dt``).

    The pair d(t) = d + t w (d = x_i - x_j, w = v_i - v_j) comes within d_min at the first root of
    |w|^2 t^2 + 2 (d.w) t + r^2 - d_min^2, where it approaches (d.w < 0) and its closest approach is
    nearer than d_min. Each fast particle walks the rows of cells (of h / ``reach``) that pass within
    ``far`` of it, fluid and walls (``rows``, ``brows``: ``UniformGrid.row_slots``), each from where it
    comes within ``far`` in x (a binary search: a row holds its particles in ascending x, grid.py) to
    where it leaves; an empty row costs one load from a small table (the cell table's lookups, two
    windows a row in a table of megabytes, took most of the pass: docs/speed.md, *Twenty-sixth
    session*). The fountain has about 150 particles that fast, most in its jets, which lie together in
    the sorted order: the threads take blocks of every ``_UNSEEN_BLOCKS``-th particle (contiguous blocks
    left one thread all of them), and the minimum does not depend on their order."""
    ext = min(2 * reach, int(math.ceil(far / cell_size)))
    plane = dims[0] * dims[1]
    h2 = h * h
    far2 = far * far
    margin = 1e-9 * h
    dmin2 = d_min * d_min
    vcut2 = v_cut * v_cut
    blocks = min(_UNSEEN_BLOCKS, max(n, 1))
    bests = np.full(blocks, dt)
    for q in prange(blocks):
        best = dt
        gap_y = np.empty(2 * ext + 1)  # squared distances to the rows' slabs in y
        for i in range(q, n, blocks):
            ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
            if ui * ui + vi * vi + wi * wi <= vcut2:
                continue
            xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
            c = cell[i]
            cy = (c // dims[0]) % dims[1]
            cz = c // plane
            y0, y1 = max(cy - ext, 0), min(cy + ext + 1, dims[1])
            for y in range(y0, y1):
                gy = slab_gap(yi, y, lo[1], cell_size, dims[1])
                gap_y[y - y0] = gy * gy
            for z in range(max(cz - ext, 0), min(cz + ext + 1, dims[2])):
                gz = slab_gap(zi, z, lo[2], cell_size, dims[2])
                if gz * gz >= far2:
                    continue
                for y in range(y0, y1):
                    g2 = gap_y[y - y0] + gz * gz
                    if g2 >= far2:
                        continue  # the whole row is out of reach
                    half = math.sqrt(far2 - g2) + margin
                    row = y + dims[1] * z
                    best = _unseen_row(pos, vel, rows[row, 0], rows[row, 1], xi, yi, zi, ui, vi, wi, half, h2, far2,
                                       dmin2, best)
                    best = _unseen_row(bpos, None, brows[row, 0], brows[row, 1], xi, yi, zi, ui, vi, wi, half, h2,
                                       far2, dmin2, best)
        bests[q] = best
    return bests.min()


@njit(cache=True, inline="always")
def _unseen_row(p, v, s, e, xi, yi, zi, ui, vi, wi, half, h2, far2, dmin2, best):
    """min(best, ``_unseen_pair`` of particle i with each of p[s:e], one row in ascending x, within ``half``
    of x_i in x); ``v`` their velocities, or None for wall particles (at rest)."""
    j = first_x_at_or_after(p, s, e, xi - half)
    while j < e:
        u = slot(j)
        if p[u, 0] >= xi + half:
            break
        if v is None:
            w0, w1, w2 = ui, vi, wi
        else:
            w0, w1, w2 = ui - v[u, 0], vi - v[u, 1], wi - v[u, 2]
        best = _unseen_pair(xi - p[u, 0], yi - p[u, 1], zi - p[u, 2], w0, w1, w2, h2, far2, dmin2, best)
        j += 1
    return best


@njit(cache=True, inline="always")
def _unseen_pair(d0, d1, d2, w0, w1, w2, h2, far2, dmin2, best):
    """min(best, the time [s] at which the pair at offset d = x_i - x_j, with relative velocity w = v_i - v_j,
    comes within sqrt(dmin2)), for a pair with h^2 <= r^2 < far2 (else best: a neighbour, the particle
    itself, or too far)."""
    r2 = d0 * d0 + d1 * d1 + d2 * d2
    if r2 < h2 or r2 >= far2:
        return best
    dw = d0 * w0 + d1 * w1 + d2 * w2
    if dw >= 0.0:
        return best  # moving apart
    ww = w0 * w0 + w1 * w1 + w2 * w2
    disc = dw * dw - ww * (r2 - dmin2)
    if disc <= 0.0:
        return best  # passes no nearer than d_min
    return min(best, (-dw - math.sqrt(disc)) / ww)


@njit(cache=True, parallel=True)
def _fill3(a, n, x, y, z):
    """a[:n] = (x, y, z)."""
    if n < LIGHT_PARALLEL_MIN:
        for i in range(n):
            _set3(a, i, x, y, z)
    else:
        for i in prange(n):
            _set3(a, i, x, y, z)


@njit(cache=True, inline="always")
def _set3(a, i, x, y, z):
    a[i, 0] = x
    a[i, 1] = y
    a[i, 2] = z


class _Timed:
    """The context manager of ``Simulation.timed``: a plain class, as contextlib's generator-based ones
    cost a few microseconds each and a step enters about twenty."""

    __slots__ = ("times", "stage", "start")

    def __init__(self, times: dict, stage: str):
        self.times = times
        self.stage = stage

    def __enter__(self) -> None:
        self.start = time.perf_counter()

    def __exit__(self, *exc) -> None:
        self.times[self.stage] = self.times.get(self.stage, 0.0) + time.perf_counter() - self.start


class StateView(dict):
    """The alive particles as numpy views: positions (N,3) [m], velocities (N,3) [m/s], density (N,)
    [kg/m^3], pressure (N,) [Pa], age (N,) [s], id (N,). Item or attribute access."""

    def __init__(self, pool: ParticleState):
        n = pool.n
        a = pool.arrays
        super().__init__(positions=a["position"][:n], velocities=a["velocity"][:n], density=a["density"][:n],
                         pressure=a["pressure"][:n], age=a["age"][:n], id=a["id"][:n])

    def __getattr__(self, name):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(name) from None


class Simulation:
    """One running scene. See docs/engine.md for the API and docs/ARCHITECTURE.md for the contract."""

    def __init__(self, scene: Scene, seed: int = 0):
        if not isinstance(scene, Scene):
            raise TypeError("Simulation needs a Scene (Scene.load(name) or Scene.from_yaml(text))")
        self.scene = scene
        self.seed = int(seed)
        self._group = scene.settings()
        self.reset()

    # ------------------------------------------------------------------ set-up
    def reset(self) -> None:
        """Back to the scene's initial state and values (live changes are dropped)."""
        scene = self.scene
        self.values: dict[str, Any] = dict(scene.values)
        v = self.values
        self.rng = np.random.default_rng(self.seed)
        self.spacing = v["fluid.spacing"]
        self.support = self.spacing * v["fluid.support_factor"]
        self.kernel = KERNELS[v["fluid.kernel"]]
        self._lattice_sum = lattice_density_sum(self.spacing, self.support, self.kernel)
        self.particle_radius = 0.5 * self.spacing
        self.lo = np.asarray(v["domain.min"], dtype=np.float64)
        self.hi = np.asarray(v["domain.max"], dtype=np.float64)

        self.solver = SOLVERS[scene.solver](self)
        self.effects = [EFFECTS[name](self) for name in scene.effects]
        #: the effects the solver takes over (``PressureSolver.absorbs``), and those whose ``accelerate`` the
        #: forces stage calls: all the others
        self.absorbed = [e for e in self.effects if self.solver.absorbs(e)]
        self._accelerating = [e for e in self.effects if e not in self.absorbed]
        self.emitter = FountainEmitter(self) if scene.has_emitter else None
        self.uses_grid = self.solver.needs_neighbours or any(e.needs_neighbours for e in self.effects)

        self.time = 0.0
        self.step_index = 0
        self.dt = 0.0
        self.emitted = 0
        self.recycled = 0
        self.clamp_count = 0
        self.rollbacks = 0
        self.guard = StepGuard(self)  # rolls back and retries blown-up steps (guard.py, issue 6)
        self.step_wall_s = 0.0
        self.calls: dict[str, int] = {"grid": 0, "density": 0, "pressure": 0,
                                      **{e.name: 0 for e in self.effects}}
        self.stage_s: dict[str, float] = {}
        self._dt_limit = math.inf  # [s] a cap on the next step (the step guard's retries)
        self._dt_land = math.inf   # [s] the time left to the end of an ``advance`` (``choose_dt``)

        self.lattice = self._scene_lattice()
        initial, depth = self._initial_fluid()
        capacity = max(v["particles.max_count"], 1)
        if initial.shape[0] > v["particles.max_count"]:
            raise SceneError("particles.max_count", f"the initial fluid has {initial.shape[0]} particles, more "
                             f"than max_count {v['particles.max_count']}", f">= {initial.shape[0]}")
        self.pool = ParticleState(capacity)
        self.particle_mass = v["fluid.rest_density"] / self._lattice_sum
        self.pool.append_block(initial, self.particle_mass * self._hydrostatic_ratio(depth), BLOCK)
        self.initial_count = initial.shape[0]

        self.grid = None
        self.walls = None
        self.neighbours = None
        self.wall_collisions = 0
        self._planes, self._cylinders = wall_surfaces(scene.boundaries)
        if self.uses_grid:
            reach = choose_reach(self.lo, self.hi, self.support, self.initial_count)
            self.grid = UniformGrid(self.lo, self.hi, self.support / reach, capacity, reach)
            self.neighbours = NeighbourLists(capacity, v["fluid.support_factor"])
            samples = sample_geometry(self.lattice, scene.boundaries, wall_layers(v["fluid.support_factor"]))
            self.walls = BoundaryParticles(samples, self.lo, self.hi, self.support, 1.0 / self._lattice_sum,
                                           v["fluid.rest_density"], reach)

    def _hydrostatic_ratio(self, depth: np.ndarray) -> np.ndarray:
        """rho / rho0 of water at rest at ``depth`` [m]: 1 + |g| d / c^2 (linearised equation of state).

        Blocks start on the rest lattice; giving each particle the mass that makes its summation
        density the hydrostatic one starts the pressure at rho g d instead of 0, so the block does
        not first sag under its weight and ring with a pressure wave of that size. (What motion
        remains at the start is the simple-cubic rest lattice relaxing into a denser packing.)
        """
        c = self.solver.sound_speed()
        g = abs(self.values["gravity"][2]) if "gravity" in self.values else 0.0
        if c == 0.0 or g == 0.0:
            return np.ones_like(depth)
        return 1.0 + g * depth / (c * c)

    def _scene_lattice(self) -> Lattice:
        """The scene's lattice, anchored on the first fluid block (else the first wall, else the domain)."""
        sc = self.scene
        for block in sc.fluid_blocks:
            if block["type"] == "box":
                return Lattice(block["min"], self.spacing)
        for b in sc.boundaries:
            if b["type"] == "basin":
                return Lattice(np.asarray(b["center"], float) - [b["radius"], b["radius"], 0.0], self.spacing)
            if b["type"] == "box":
                return Lattice(b["min"], self.spacing)
        return Lattice(self.lo, self.spacing)

    def _initial_fluid(self) -> tuple[np.ndarray, np.ndarray]:
        """Fluid blocks at rest on the scene lattice; also each particle's depth below its block's
        surface [m]."""
        s = self.spacing
        parts = [np.zeros((0, 3))]
        depths = [np.zeros(0)]
        basins = [b for b in self.scene.boundaries if b["type"] == "basin"]
        nozzles = [b for b in self.scene.boundaries if b["type"] == "nozzle"]
        for block in self.scene.fluid_blocks:
            if block["type"] == "box":
                pts = box_fluid(self.lattice, block["min"], block["max"])
            else:
                pts = basin_fluid(self.lattice, basins[0], block["depth"], nozzles)
            parts.append(pts)
            depths.append(pts[:, 2].max() + 0.5 * s - pts[:, 2] if len(pts) else np.zeros(0))
        return np.concatenate(parts), np.concatenate(depths)

    # ------------------------------------------------------------------ stages (used by solvers)
    def timed(self, stage: str) -> "_Timed":
        """``with sim.timed(stage):`` adds the block's wall time [s] to ``stage_s[stage]``."""
        return _Timed(self.stage_s, stage)

    def count(self, name: str, times: int = 1) -> None:
        """Count ``times`` launches of a component's kernel (reported in stats()['calls']; none: no entry)."""
        if times:
            self.calls[name] = self.calls.get(name, 0) + times

    def update_neighbours(self) -> None:
        """Sort particles by grid cell and reorder every particle array into that order."""
        if not self.uses_grid:
            return
        # on TBB the grid's loops, all light, go serial by themselves (kernels.LIGHT_PARALLEL_MIN)
        few = wakeups_are_slow() and self.pool.n < GRID_PARALLEL_MIN
        with self.timed("grid"), numba_threads(1 if few else None):
            order = self.grid.sort(self.pool.arrays["position"], self.pool.n)
            self.pool.reorder(order)
            self.count("grid")

    def compute_density(self) -> None:
        if not self.uses_grid:
            return
        with self.timed("density"):
            a = self.pool.arrays
            self.neighbours.density(a["position"], a["mass"], self.pool.n, self.grid, self.walls, self.support,
                                    self.kernel, a["density"])
            self.count("density")

    def apply_effects(self) -> None:
        """Reset the acceleration to the effects' uniform accelerations (gravity), then let every listed
        effect add its own (but those the solver takes over: ``PressureSolver.absorbs``)."""
        with self.timed("forces"):
            base = [0.0, 0.0, 0.0]
            for effect in self.effects:
                uniform = effect.uniform_acceleration()
                if uniform is not None:
                    base = [b + u for b, u in zip(base, uniform)]
                    self.count(effect.name)
            _fill3(self.pool.arrays["acceleration"], self.pool.n, base[0], base[1], base[2])
            for effect in self._accelerating:
                effect.accelerate()

    def choose_dt(self, sound_speed: float) -> float:
        """dt = min(dt_max, cfl * spacing / (c + max speed), 0.25 sqrt(spacing / max |a|))
        (Monaghan 1992 sec. 10.3), each effect's own stability limit (``Effect.max_dt``), and never
        past the end of an ``advance``.

        With a neighbour grid the speed limit counts only particles that have a fluid or wall
        neighbour this step; one without any (spray) is at least a support radius h from everything,
        so it may move (support_factor - 1 - cfl) spacings (at least cfl spacings) in the step and a
        neighbour coming at it cfl spacings: they still end at least a spacing apart, and its next step
        sees the pair (the corner spray that set the peer dam break's step).

        ``time.step_speed: closing`` takes the fastest speed at which a neighbour pair closes in
        (fluid pairs, and wall neighbours at rest) instead: a pair moving apart or side by side changes
        no density (d rho_i/dt = sum_j m_j v_ij . grad W_ij), so jets leaving a nozzle and spray flying
        apart are not held to the step of their speed. The pairs that are not yet neighbours keep what
        the lone bound gave a particle without neighbours coming at one at rest: they end the step at
        least d_min = h - lone apart (1.2 spacings at CFL 0.8; two such particles coming at each other
        it let come to h - 2 lone), each pair on its own path (``_unseen_step``): a pair of particles
        each slower than lone / (2 dt) closes in by at most lone, a pair farther apart than 2 h by at
        most 2 h - d_min while the fastest particle crosses (2 h - d_min) / 2, and each faster
        particle's pairs (fluid and wall) are followed along their straight paths, those nearer than
        d_min + 2 x the fastest speed x dt (at most 2 h: one farther apart cannot come within d_min in
        the step, so the result is the same as over all pairs within 2 h). Holding
        every particle to the lone bound instead held the DFSPH fountain at CFL 0.8 to 2.87 ms, its
        fresh jets' 7 m/s, where its closing speeds allow 3.6 ms (docs/speed.md, *Twenty-fifth
        session*)."""
        with self.timed("timestep"):
            v, st = self.values, self.pool
            dt = v["time.dt_max"]
            nl = self.neighbours
            split = nl is not None and st.n > 0
            count, wall_count = (nl.count, nl.wall_count) if split else (_NO_COUNT, _NO_COUNT)
            vmax, vfree, amax = _max_norms(st.arrays["velocity"], st.arrays["acceleration"], st.n, count, wall_count,
                                           split)
            cfl = v["time.cfl"]
            lone = max(v["fluid.support_factor"] - 1.0 - cfl, cfl) * self.spacing  # [m] a step, unseen neighbours
            closing = split and v["time.step_speed"] == "closing"
            if closing:
                a = st.arrays
                fastest = max(vmax, vfree)
                vfree = 0.0  # the unseen pairs' bound follows
                vmax = _closing_speed(a["position"], a["velocity"], st.n, nl.nbr, nl.count, self.walls.position,
                                      nl.wall_nbr, nl.wall_count)
            if sound_speed + vmax > 0.0:
                dt = min(dt, cfl * self.spacing / (sound_speed + vmax))
            if vfree > 0.0:
                dt = min(dt, lone / vfree)
            if amax > 0.0:
                dt = min(dt, FORCE_FACTOR * math.sqrt(self.spacing / amax))
            for effect in self.effects:
                dt = min(dt, effect.max_dt())
            dt = min(dt, self._dt_limit)
            if closing and fastest > 0.0:
                h = self.support
                d_min = max(h - lone, 0.0)  # [m] how near the lone bound let a particle come to one at rest
                dt = min(dt, (2.0 * h - d_min) / (2.0 * fastest))
                # a pair farther apart than d_min + 2 fastest dt still ends the step farther than d_min
                far = min(2.0 * h, (d_min + 2.0 * fastest * dt) * (1.0 + 1e-6))
                if far > h:
                    g, a = self.grid, st.arrays
                    dt = _unseen_step(a["position"], a["velocity"], st.n, g.cell, g.row_slots(), g.dims, g.lo,
                                      g.cell_size, g.reach, h, d_min, 0.5 * (h - d_min) / dt, far,
                                      self.walls.position, self.walls.row_slots, dt)
            return self._landing(dt)

    def _landing(self, dt: float) -> float:
        """The step an ``advance`` takes towards its end, ``_dt_land`` [s] away: the time left split evenly
        over as many steps as dt needs for it (all of it when one does), rather than full steps and a
        short remainder. DFSPH's pressure is the impulse that projects a step's velocities over that
        step, and the constant-density solve removes the compression left by the last one, so a short
        remainder reads as a pressure many times too high and warm-starts the next solve with it: the
        tank at CFL 0.8 (3.07 ms steps), advanced to each sample with a 0.8 ms remainder, read a
        pressure-profile error of 0.44 rho0 g H against 0.065 when stepped to the samples without one
        (docs/accuracy.md). It takes the same number of steps; a 1e-9 relative slack keeps an interval of
        exactly k steps at k."""
        left = self._dt_land
        if left == math.inf:  # not within an advance
            return dt
        if left <= dt * (1.0 + 1e-9):
            return left
        return left / math.ceil(left / dt * (1.0 - 1e-9))

    def integrate(self, dt: float) -> None:
        with self.timed("integration"):
            a = self.pool.arrays
            _symplectic_euler(a["position"], a["velocity"], a["acceleration"], a["age"], self.pool.n, dt)

    def enforce_boundaries(self, dt: float) -> None:
        with self.timed("boundary"):
            for effect in self.effects:
                effect.after_integration(dt)
            a = self.pool.arrays
            if self._planes.shape[0] or self._cylinders.shape[0]:
                gap = self.values["fluid.wall_gap"] * self.spacing  # [m]
                self.wall_collisions += collide(a["position"], a["velocity"], self.pool.n, dt, self._planes,
                                                self._cylinders, a["pressure"], gap)
            self.clamp_count += clamp_to_domain(a["position"], a["velocity"], self.pool.n, self.lo, self.hi)

    def emit(self, dt: float) -> None:
        """Recycle expired particles (and any beyond max_count), then emit."""
        with self.timed("emission"):
            st, v = self.pool, self.values
            if self.emitter is not None:
                self.recycled += st.retire_expired(v["particles.lifetime"])
            excess = st.n - v["particles.max_count"]
            if excess > 0:
                self._retire_oldest(excess)
            if self.emitter is not None:
                self.emitter.emit(dt)

    def _retire_oldest(self, count: int) -> None:
        """Retire ``count`` particles, emitted ones first, oldest first (after a cut of max_count)."""
        a = self.pool.arrays
        n = self.pool.n
        key = np.lexsort((-a["age"][:n], -a["kind"][:n].astype(np.int64)))
        rows = np.sort(key[:count])[::-1].astype(np.int64)
        self.recycled += rows.size
        self.pool.remove_rows(np.ascontiguousarray(rows))

    # ------------------------------------------------------------------ public API
    def step(self) -> float:
        """One time step, under the step guard (guard.py); returns dt [s], or 0.0 while paused.

        It runs on numba's thread count (``numba.set_num_threads``), or on one thread while the pool
        holds fewer particles than ``TBB_PARALLEL_MIN`` (on numba's OpenMP layer, ``wakeups_are_slow``:
        than the solver's ``parallel_min_particles``): there waking the workers costs more than they
        save (on OpenMP a 1,840-particle DFSPH fountain took 2.3 ms per step on one thread, 4.9 on two)."""
        t0 = time.perf_counter()
        self.stage_s = {}
        few = self.pool.n < (self.solver.parallel_min_particles if wakeups_are_slow() else TBB_PARALLEL_MIN)
        with numba_threads(1 if few else None):
            dt = self.guard.step()
        if dt > 0.0:
            self.time += dt
            self.dt = dt
            self.step_index += 1
        self.step_wall_s = time.perf_counter() - t0
        return dt

    def advance(self, seconds: float) -> int:
        """Take as many adaptive steps as needed to advance ``seconds`` of simulated time; returns steps."""
        if isinstance(seconds, bool) or not isinstance(seconds, (int, float, np.integer, np.floating)):
            raise SettingError("seconds", f"expected a number, got {type(seconds).__name__} {seconds!r}", ">= 0")
        seconds = float(seconds)
        if not math.isfinite(seconds) or seconds < 0:
            raise SettingError("seconds", f"must be finite and >= 0, got {seconds}", ">= 0")
        end = self.time + seconds
        steps = 0
        try:
            while end - self.time > 1e-12 * max(1.0, abs(end)):
                self._dt_land = end - self.time
                if self.step() == 0.0:  # paused by the step guard
                    break
                steps += 1
        finally:
            self._dt_land = math.inf
        if steps and self.guard.paused_reason is None:
            self.time = max(self.time, end)
        return steps

    @property
    def state(self) -> "StateView":
        """Views of the alive particles (no copy; valid until the next step or set)."""
        return StateView(self.pool)

    def settings(self) -> SettingGroup:
        """The declared settings of this scene's components (core, solver, effects, emitter)."""
        return self._group

    def get(self, key: str) -> Any:
        self._group.get(key)
        return self.values[key]

    def set(self, key: str, value: Any) -> None:
        """Change a live setting between steps, validated as in scene loading; on any error nothing changes."""
        setting = self._group.get(key)
        new = setting.validate(value)
        if not setting.live:
            raise SettingError(key, "is fixed when the scene loads",
                               f"build a new Simulation from scene.with_overrides({{{key!r}: ...}})")
        self.values[key] = new
        if key == "fluid.rest_density":
            ratio = new / (self.particle_mass * self._lattice_sum)
            self.particle_mass = new / self._lattice_sum
            self.pool.arrays["mass"][: self.pool.n] *= ratio
            if self.walls is not None:
                self.walls.set_rest_density(new)
        elif key == "particles.max_count":
            self.pool.grow(new)
            if self.grid is not None:
                self.grid.reserve(new)
                self.neighbours.reserve(new)
        for component in [self.solver, *self.effects, self.emitter]:
            if component is not None and any(s.key == key for s in component.SETTINGS):
                component.on_change(key, new)

    def geometry(self) -> list[dict]:
        """Static scene geometry (SI, z-up): the domain, then each boundary item."""
        items = [{"type": "domain", "min": list(self.values["domain.min"]), "max": list(self.values["domain.max"])}]
        for b in self.scene.boundaries:
            items.append({k: (list(v) if isinstance(v, list) else v) for k, v in b.items()})
        if self.walls is not None:
            items.append({"type": "boundary_particles", "count": int(self.walls.n)})
        return items

    def stats(self) -> dict:
        st = self.pool
        n = st.n
        a = st.arrays
        rho0 = self.values["fluid.rest_density"]
        if self.uses_grid and n:
            excess = np.maximum(a["density"][:n] / rho0 - 1.0, 0.0)
            err_mean, err_max = float(excess.mean()), float(excess.max())
        else:
            err_mean = err_max = 0.0
        speed2 = np.einsum("ij,ij->i", a["velocity"][:n], a["velocity"][:n])
        return {
            "time": self.time,
            "step": self.step_index,
            "dt": self.dt,
            "step_wall_s": self.step_wall_s,
            "alive": n,
            "initial": self.initial_count,
            "emitted": self.emitted,
            "recycled": self.recycled,
            "capacity": st.capacity,
            "density_error_mean": err_mean,
            "density_error_max": err_max,
            # a plain sum, not np.dot: numpy's OpenBLAS runs a dot of more than 10,000 on its own threads,
            # which then spin on the cores numba's threads need (a step at 32k particles on 2 threads
            # took 48 ms with stats() called after each, 28-32 without)
            "kinetic_energy": float(0.5 * (a["mass"][:n] * speed2).sum()),
            "max_speed": float(math.sqrt(speed2.max())) if n else 0.0,
            "solver": self.solver.name,
            "solver_iterations": self.solver.iterations,
            "sound_speed": self.solver.sound_speed(),
            "effects": [e.name for e in self.effects],
            "stage_s": dict(self.stage_s),
            "calls": dict(self.calls),
            "clamp_count": self.clamp_count,
            "rollbacks": self.rollbacks,
            "paused": self.guard.paused_reason is not None,
            "paused_reason": self.guard.paused_reason,
            "wall_collisions": self.wall_collisions,
            "boundary_particles": 0 if self.walls is None else int(self.walls.n),
            "neighbour_grid": self.grid is not None,
        }
