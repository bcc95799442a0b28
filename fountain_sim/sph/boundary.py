"""Solid walls: boundary particles coupled as in Akinci et al. (2012), "Versatile rigid-fluid coupling
for incompressible SPH", an analytic no-tunnelling guard, and the last-resort domain clamp.

Walls and initial fluid are sampled on one cubic lattice of the particle spacing (the scene's
lattice: cells of one spacing whose centres are the particles). A wall is the set of lattice cells in
a shell as thick as the kernel reaches (``ceil(support_factor - 1/2)`` layers) behind its surface, so
a fluid particle next to a wall, in an edge or in a corner sees the same full neighbourhood as one
in the bulk. Each boundary particle b carries psi_b = rho0 V_b (Akinci's boundary "mass"), with V_b
the volume of one lattice cell at rest (1 / sum_j W on the lattice, as for a fluid particle): Akinci's
V_b = 1 / sum_k W_bk is made for a single layer and over-weights the inner layer of a thick shell,
and a single layer leaves edges and corners under-dense (then pressure, clamped at 0, does not push
and fluid leaks). Fluid particles add sum_b psi_b W_ib to their density (Akinci eq. 6) and feel
-psi_b 2 p_i / rho_i^2 grad W_ib (Akinci eq. 10 with the pressure mirrored onto the wall).
Walls are static, so they are sorted into their own grid once, and each half cell of that grid
keeps the wall particles within reach of it (``half_cell_tables``), which the density pass tests.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .grid import UniformGrid, row_span
from .kernels import LIGHT_PARALLEL_MIN


class Lattice:
    """The scene's particle lattice: centres origin + spacing * (i + 1/2) for integer i (per axis)."""

    def __init__(self, origin, spacing: float):
        self.origin = np.asarray(origin, dtype=np.float64)
        self.spacing = float(spacing)

    def points(self, lo, hi) -> np.ndarray:
        """All lattice centres inside the box [lo, hi] (a tiny tolerance keeps centres on a face)."""
        s, o = self.spacing, self.origin
        eps = 1e-9 * s
        axes = []
        for a in range(3):
            i0 = math.ceil((lo[a] - o[a]) / s - 0.5 - 1e-9)
            i1 = math.floor((hi[a] - o[a]) / s - 0.5 + 1e-9)
            c = o[a] + s * (np.arange(i0, i1 + 1) + 0.5)
            axes.append(c[(c >= lo[a] - eps) & (c <= hi[a] + eps)])
        g = np.meshgrid(*axes, indexing="ij")
        return np.stack([x.ravel() for x in g], 1)

    def cells(self, lo, hi) -> np.ndarray:
        """Centres of the cells lying wholly inside [lo, hi] (fills a box exactly when its faces are on
        cell faces)."""
        half = 0.5 * self.spacing
        return self.points(np.asarray(lo, float) + half, np.asarray(hi, float) - half)


def wall_layers(support_factor: float) -> int:
    """Layers behind a wall surface that the kernel of a fluid particle touching the wall reaches."""
    return max(1, math.ceil(support_factor - 0.5 - 1e-9))


def _radius_xy(points: np.ndarray, center) -> np.ndarray:
    return np.hypot(points[:, 0] - center[0], points[:, 1] - center[1])


def box_fluid(lattice: Lattice, lo, hi) -> np.ndarray:
    return lattice.cells(lo, hi)


def basin_fluid(lattice: Lattice, basin: dict, depth: float, nozzles: list[dict]) -> np.ndarray:
    """Lattice cells inside the basin up to ``depth``, outside any nozzle column."""
    c, r = np.asarray(basin["center"], float), basin["radius"]
    pts = lattice.cells(c - [r, r, 0.0], c + [r, r, depth])
    keep = _radius_xy(pts, c) <= r - 0.5 * lattice.spacing
    for nz in nozzles:
        keep &= ~_in_nozzle(pts, nz, lattice.spacing)
    return pts[keep]


def _in_nozzle(pts: np.ndarray, nz: dict, s: float) -> np.ndarray:
    q = np.asarray(nz["position"], float)
    return (_radius_xy(pts, q) < nz["radius"] + 0.5 * s) & (pts[:, 2] > q[2] - nz["height"] - 0.5 * s) & \
        (pts[:, 2] < q[2] + 0.5 * s)


def sample_box(lattice: Lattice, lo, hi, layers: int, open_top: bool = True) -> np.ndarray:
    """Shell of cells around a container [lo, hi] (floor, four walls, lid unless open_top)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    t = layers * lattice.spacing
    outer_hi = hi + t
    if open_top:
        outer_hi[2] = hi[2]
    pts = lattice.cells(lo - t, outer_hi)
    half = 0.5 * lattice.spacing
    inside = np.all((pts > lo + half - 1e-9 * t) & (pts < hi - half + 1e-9 * t), axis=1)
    if open_top:
        inside |= np.all((pts[:, :2] > lo[:2]) & (pts[:, :2] < hi[:2]), axis=1) & (pts[:, 2] > lo[2])
    return pts[~inside]


def sample_basin(lattice: Lattice, center, radius: float, height: float, layers: int) -> np.ndarray:
    """Cylindrical basin: a floor slab under its centre and a wall ring up to ``height``."""
    s = lattice.spacing
    c = np.asarray(center, float)
    inner = radius - 0.5 * s  # fluid cells have centres within this radius
    outer = inner + layers * s
    pts = lattice.points(c - [outer, outer, layers * s], c + [outer, outer, height])
    r = _radius_xy(pts, c)
    floor = (pts[:, 2] < c[2]) & (r <= outer)
    ring = (r > inner) & (r <= outer)
    return pts[floor | ring]


def sample_nozzle(lattice: Lattice, nozzle: dict, layers: int) -> np.ndarray:
    """Solid column: the cells a basin fill leaves out for it, as deep as the kernel reaches."""
    s = lattice.spacing
    q = np.asarray(nozzle["position"], float)
    r_out = nozzle["radius"] + 0.5 * s
    pts = lattice.points(q - [r_out, r_out, nozzle["height"] + s], q + [r_out, r_out, s])
    inside = _in_nozzle(pts, nozzle, s)
    r = _radius_xy(pts, q)
    near_side = r >= r_out - layers * s
    near_top = pts[:, 2] >= q[2] + 0.5 * s - layers * s
    return pts[inside & (near_side | near_top)]


def sample_geometry(lattice: Lattice, items: list[dict], layers: int) -> np.ndarray:
    """Boundary particles for the scene's ``boundaries:`` list (duplicates merged)."""
    parts = [np.zeros((0, 3))]
    for item in items:
        t = item["type"]
        if t == "box":
            parts.append(sample_box(lattice, item["min"], item["max"], layers, item["open_top"]))
        elif t == "basin":
            parts.append(sample_basin(lattice, item["center"], item["radius"], item["height"], layers))
        elif t == "nozzle":
            parts.append(sample_nozzle(lattice, item, layers))
        else:  # pragma: no cover - the scene schema rejects other types
            raise ValueError(t)
    pts = np.concatenate(parts)
    keys = np.round((pts - lattice.origin) / lattice.spacing * 2.0).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return pts[np.sort(first)]


@njit(cache=True, inline="always")
def half_cell(c, upper, lo, cell, first, last, margin):
    """Bounds (below, above) [m] along one axis of the lower (``upper`` 0) or upper (1) half of cell c
    (cells ``first``..``last`` on that axis), widened by ``margin``; the outer half of a border cell
    reaches to infinity, since points outside the grid are binned into the border cells. A point of
    cell c is in the upper half when coord >= lo + (c + 0.5) cell (``density._slab_pairs``)."""
    below = lo + (c + 0.5 * upper) * cell - margin
    above = lo + (c + 0.5 + 0.5 * upper) * cell + margin
    if upper == 0 and c == first:
        below = -np.inf
    if upper == 1 and c == last:
        above = np.inf
    return below, above


@njit(cache=True)
def _half_cell_walls(bpos, bspan, dims, lo, cell, reach, pad, h2, cx, cy, cz, half, out, at):
    """The wall rows within sqrt(h2) of half-cell ``half`` (bit 0 x, 1 y, 2 z: the upper half) of cell
    (cx, cy, cz), in ascending order, written to out[at:] when out is large enough; returns how many."""
    margin = 1e-6 * cell  # a point binned by floor((x - lo) / cell) may lie a rounding error outside its cell
    x0, x1 = half_cell(cx, half & 1, lo[0], cell, pad, dims[0] - 1 - pad, margin)
    y0, y1 = half_cell(cy, (half >> 1) & 1, lo[1], cell, 0, dims[1] - 1, margin)
    z0, z1 = half_cell(cz, (half >> 2) & 1, lo[2], cell, 0, dims[2] - 1, margin)
    count = 0
    for dz in range(-reach, reach + 1):
        z = cz + dz
        if z < 0 or z >= dims[2]:
            continue
        for dy in range(-reach, reach + 1):
            y = cy + dy
            if y < 0 or y >= dims[1]:
                continue
            s, e = row_span(bspan, dims, cx, y, z, reach)
            for b in range(s, e):
                px, py, pz = bpos[b, 0], bpos[b, 1], bpos[b, 2]
                d0 = max(x0 - px, px - x1, 0.0)
                d1 = max(y0 - py, py - y1, 0.0)
                d2 = max(z0 - pz, pz - z1, 0.0)
                if d0 * d0 + d1 * d1 + d2 * d2 < h2:
                    if at + count < out.shape[0]:
                        out[at + count] = b
                    count += 1
    return count


@njit(cache=True)
def half_cell_tables(bpos, bspan, dims, lo, cell, reach, pad, h):
    """Per fluid-grid cell, the wall particles that can lie within ``h`` [m] of a point in each of
    its eight half cells (halved on each axis), for the density pass: ``first[c]`` is the row of cell
    c's first half cell in ``spans`` (eight rows, half-cell index 4 z + 2 y + x with 1 for an upper
    half), or -1 when no wall lies within reach of the cell; ``spans[q]`` is the range of half cell
    q's wall rows in ``rows``, ascending. On the fountain's basin water a half cell holds about 4 x the
    wall neighbours of a point in it (25 candidates for 6.5), where the rows of the grid's cells around
    the point, each cut at the reach left in x, held about 8 x (55; ``docs/experiments/half_cell_walls.py``).
    Built once per scene in O(cells + entries); each wall particle is listed in about 75 half cells."""
    plane = dims[0] * dims[1]
    first = np.full(plane * dims[2], -1, dtype=np.int32)
    cells = 0
    for cz in range(dims[2]):
        for cy in range(dims[1]):
            for cx in range(pad, dims[0] - pad):
                near = False
                for dz in range(-reach, reach + 1):
                    for dy in range(-reach, reach + 1):
                        z, y = cz + dz, cy + dy
                        if 0 <= z < dims[2] and 0 <= y < dims[1]:
                            s, e = row_span(bspan, dims, cx, y, z, reach)
                            near = near or s < e
                if near:
                    first[cx + dims[0] * (cy + dims[1] * cz)] = 8 * cells
                    cells += 1
    spans = np.zeros((8 * cells, 2), dtype=np.int32)
    h2 = h * h
    none = np.zeros(0, dtype=np.int32)
    total = 0
    for c in range(first.size):
        if first[c] >= 0:
            cx, cy, cz = c % dims[0], (c // dims[0]) % dims[1], c // plane
            for half in range(8):
                q = first[c] + half
                spans[q, 0] = total
                total += _half_cell_walls(bpos, bspan, dims, lo, cell, reach, pad, h2, cx, cy, cz, half, none, 0)
                spans[q, 1] = total
    rows = np.zeros(total, dtype=np.int32)
    for c in range(first.size):
        if first[c] >= 0:
            cx, cy, cz = c % dims[0], (c // dims[0]) % dims[1], c // plane
            for half in range(8):
                q = first[c] + half
                _half_cell_walls(bpos, bspan, dims, lo, cell, reach, pad, h2, cx, cy, cz, half, rows, spans[q, 0])
    return first, spans, rows


def wall_grid(lo, hi, support: float, n: int, reach: int) -> UniformGrid:
    """The grid the walls are sorted on: the fluid grid's cells (``Simulation`` builds both alike).
    Only the tables are kept from it."""
    return UniformGrid(lo, hi, support / reach, max(n, 1), reach)


class BoundaryParticles:
    """Static wall samples sorted on a grid identical to the fluid grid (``wall_grid``); ``psi`` [kg] per
    particle. ``first``, ``spans``, ``rows``: the walls each half cell of that grid can reach
    (``half_cell_tables``), which the density pass tests; ``row_slots`` the grid's rows of cells."""

    def __init__(self, positions: np.ndarray, lo, hi, support: float, rest_volume: float, rest_density: float,
                 reach: int = 1):
        n = positions.shape[0]
        g = wall_grid(lo, hi, support, n, reach)
        pos = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
        if n:  # by cell, within a cell by x: the tables list each half cell's walls in ascending order
            pos = pos[g.sort(pos, n)]
        self.position = np.ascontiguousarray(pos)
        self.n = n
        #: each row of the wall grid's cells as sorted slots (``UniformGrid.row_slots``): the step controller's
        #: search past the support
        self.row_slots = g.row_slots()
        self.first, self.spans, self.rows = half_cell_tables(self.position, g.span, g.dims, g.lo, g.cell_size,
                                                             g.reach, g.pad, support)
        self.volume = np.full(n, rest_volume)
        self.psi = np.zeros(n)
        self.set_rest_density(rest_density)

    def set_rest_density(self, rest_density: float) -> None:
        np.multiply(self.volume, rest_density, out=self.psi)


@njit(cache=True, parallel=True)
def clamp_to_domain(pos, vel, n, lo, hi):
    """Last resort: put particles that left the domain back on its face and stop their outward
    velocity. Returns how many coordinates were clamped; walls should keep this at 0."""
    if n < LIGHT_PARALLEL_MIN:
        count = 0
        for i in range(n):
            count += _clamp_row(pos, vel, i, lo, hi)
        return count
    total = 0
    for i in prange(n):
        total += _clamp_row(pos, vel, i, lo, hi)
    return total


@njit(cache=True, inline="always")
def _clamp_row(pos, vel, i, lo, hi):
    count = 0
    for a in range(3):
        if pos[i, a] < lo[a]:
            pos[i, a] = lo[a]
            if vel[i, a] < 0.0:
                vel[i, a] = 0.0
            count += 1
        elif pos[i, a] > hi[a]:
            pos[i, a] = hi[a]
            if vel[i, a] > 0.0:
                vel[i, a] = 0.0
            count += 1
    return count


# ------------------------------------------------------------------------------ analytic collision
#: plane rows: axis, offset, shape (0: rectangle, 1: disk), then rect (u0, u1, v0, v1) on the other two
#: axes in order, or disk (cx, cy, r, unused) for z planes
#: cylinder rows (vertical): cx, cy, radius, zmin, zmax
def wall_surfaces(items: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """The geometric wall surfaces of the scene, as (planes, cylinders) arrays for ``collide``."""
    planes, cylinders = [], []
    for item in items:
        t = item["type"]
        if t == "box":
            lo, hi = item["min"], item["max"]
            for axis in range(3):
                u, v = [a for a in range(3) if a != axis]
                for offset in (lo[axis], hi[axis]):
                    if axis == 2 and offset == hi[2] and item["open_top"]:
                        continue
                    planes.append([axis, offset, 0, lo[u], hi[u], lo[v], hi[v]])
        elif t == "basin":
            cx, cy, z0 = item["center"]
            planes.append([2, z0, 1, cx, cy, item["radius"], 0.0])
            cylinders.append([cx, cy, item["radius"], z0, z0 + item["height"]])
        elif t == "nozzle":
            cx, cy, top = item["position"]
            planes.append([2, top, 1, cx, cy, item["radius"], 0.0])
            cylinders.append([cx, cy, item["radius"], top - item["height"], top])
    return (np.asarray(planes, dtype=np.float64).reshape(-1, 7),
            np.asarray(cylinders, dtype=np.float64).reshape(-1, 5))


@njit(cache=True, parallel=True)
def collide(pos, vel, n, dt, planes, cylinders, pressure, gap):
    """Stop particles that crossed a wall surface during the last step (old position x - dt v).

    Boundary particles repel only compressed fluid (pressure is clamped at 0), so a lone spray
    particle, whose density stays below rho0 even at a wall, would pass straight through. Here such
    a particle is put back on the side it came from with its normal velocity removed (inelastic, free
    slip). Returns the number of such corrections.

    A particle without pressure (``pressure`` <= 0: no wall force holds it) is stopped ``gap`` [m] off
    the surface, where the centre of fluid resting on the wall sits (half a spacing), when it crosses
    that level or the surface; others a hair off the surface. Stopped on the surface itself, a spray
    particle sat half a spacing deeper in the wall shell than its neighbours would: when the flow
    arrived, the wall's share of its density compressed it 4-5 % more than them and the pressure shot
    it off the floor (WCSPH dam break at a/12: 9.5 m/s upward, twice the column's free-fall speed; with
    the gap 4.2 m/s; a/32: 16 m/s, out of the domain). The count then includes a film sliding on a wall
    at the gap (a/12, 0.7 s: 157k instead of 27k corrections).
    """
    count = 0
    eps = 1e-6
    for i in prange(n):
        g = gap if pressure[i] <= 0.0 else 0.0
        stop = max(g, eps)
        # faces are widened by this step's travel, so a particle crossing an edge or a corner of two
        # faces (where it may cross each plane just beside the other face) is caught by one of them
        margin = dt * math.sqrt(vel[i, 0] ** 2 + vel[i, 1] ** 2 + vel[i, 2] ** 2) + 1e-9
        for k in range(planes.shape[0]):
            axis = int(planes[k, 0])
            off = planes[k, 1]
            new = pos[i, axis] - off
            old = new - dt * vel[i, axis]
            side = 1.0 if old >= 0.0 else -1.0
            d_old = side * old
            d_new = side * new
            if not (d_new < 0.0 <= d_old or d_new < g <= d_old):
                continue
            f = (d_old - min(g, d_old)) / (d_old - d_new)  # fraction of the step at which it crossed
            inside = False
            if planes[k, 2] == 0.0:
                u = 1 if axis == 0 else 0
                v = 1 if axis == 2 else 2
                pu = pos[i, u] - dt * vel[i, u] * (1.0 - f)
                pv = pos[i, v] - dt * vel[i, v] * (1.0 - f)
                inside = planes[k, 3] - margin <= pu <= planes[k, 4] + margin and \
                    planes[k, 5] - margin <= pv <= planes[k, 6] + margin
            else:
                px = pos[i, 0] - dt * vel[i, 0] * (1.0 - f) - planes[k, 3]
                py = pos[i, 1] - dt * vel[i, 1] * (1.0 - f) - planes[k, 4]
                rr = planes[k, 5] + margin
                inside = px * px + py * py <= rr * rr
            if inside:
                pos[i, axis] = off + side * stop
                vel[i, axis] = 0.0
                count += 1
        for k in range(cylinders.shape[0]):
            z = pos[i, 2]
            if z < cylinders[k, 3] - margin or z > cylinders[k, 4] + margin:
                continue
            r = cylinders[k, 2]
            dx = pos[i, 0] - cylinders[k, 0]
            dy = pos[i, 1] - cylinders[k, 1]
            ox = dx - dt * vel[i, 0]
            oy = dy - dt * vel[i, 1]
            rn = math.sqrt(dx * dx + dy * dy)
            ro = math.sqrt(ox * ox + oy * oy)
            side = 1.0 if ro >= r else -1.0
            d_old = side * (ro - r)
            d_new = side * (rn - r)
            if not (d_new < 0.0 <= d_old or d_new < g <= d_old) or rn == 0.0:
                continue
            target = r + side * min(stop, r if side < 0.0 else stop)
            nx = dx / rn
            ny = dy / rn
            pos[i, 0] = cylinders[k, 0] + nx * target
            pos[i, 1] = cylinders[k, 1] + ny * target
            vn = vel[i, 0] * nx + vel[i, 1] * ny
            vel[i, 0] -= vn * nx
            vel[i, 1] -= vn * ny
            count += 1
    return count
