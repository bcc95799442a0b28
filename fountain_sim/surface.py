"""Water-surface reconstruction: particle positions [m] -> a closed triangle mesh [m].

Method (no ROS, no Rerun; the bridge node calls ``reconstruct_surface`` at its own rate):

1. Spray: particles are binned into cubic cells one kernel radius wide; cells that touch (26-neighbours)
   form a cluster. Every pair of particles closer than the kernel radius lands in the same or in
   touching cells, so two particles whose kernels overlap are always in one cluster. Clusters of fewer
   than ``surface.min_cluster`` particles are spray: left out of the surface (they stay visible as points).
2. Field: each remaining particle is splatted into a normalised colour field on a grid of cell
   spacing / ``surface.resolution``, covering only the water's bounding box plus one kernel radius:
   phi(x) = sum_j k(|x - x_j| / R) / n0, with the kernel k(s) = max(0, 1 - s^2)^3 of
   Zhu & Bridson (2005, "Animating sand as a fluid", sec. 6.1), R = ``surface.smoothing`` x spacing,
   and n0 the same sum over a full cubic lattice of the particle spacing. So phi = 1 inside water at
   rest spacing, 0 far away, and about 1/2 on a flat free surface (the colour field of
   Mueller et al. 2003, normalised to the rest number density).
3. Mesh: the iso-surface phi = ``surface.iso`` is extracted with marching cubes 33 (Lewiner et al. 2003,
   ``skimage.measure.marching_cubes``), block by block over the blocks that particles touch, and inside
   a block only over the cubes the level crosses, so the empty parts of a tall bounding box (jets) cost
   nothing. Vertices are identified by their grid edge, which welds the blocks into one watertight mesh;
   each is placed on its edge by linear interpolation of the global field. Normals are -grad phi
   (central differences on the grid, interpolated trilinearly to the vertex): smooth, pointing out.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields
from typing import Any, Mapping

import numpy as np
from numba import njit
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from skimage.measure import marching_cubes

from fountain_sim.settings import Setting, SettingGroup

SURFACE_SETTINGS = (
    Setting("surface.resolution", "float", 2.0, "grid cells per particle spacing (cell = spacing / this; "
            "splat cost grows as (resolution x smoothing)^3)", minimum=0.5, maximum=4.0),
    Setting("surface.iso", "float", 0.5, "iso level as a fraction of the rest particle density "
            "(0.5: a flat surface lies half a spacing above the top particle layer)",
            minimum=0.05, maximum=0.95),
    Setting("surface.smoothing", "float", 2.0, "kernel radius in particle spacings (larger: smoother, rounder)",
            minimum=1.0, maximum=3.0),
    Setting("surface.min_cluster", "int", 20, "smaller particle clusters are spray, drawn as points only",
            minimum=1, maximum=1_000_000_000),
)
_GROUP = SettingGroup(SURFACE_SETTINGS)

#: Marching cubes runs on cubes of BLOCK^3 cells at a time (a 33^3 float32 copy, 144 kB).
BLOCK = 32
#: Refuse grids above this many points (the field is allocated lazily, but indices must stay sane).
MAX_GRID_POINTS = 500_000_000


@dataclass(frozen=True)
class SurfaceSettings:
    """The values of ``SURFACE_SETTINGS``, validated by their declarations (bad values raise SettingError)."""

    resolution: float = _GROUP.get("surface.resolution").default
    iso: float = _GROUP.get("surface.iso").default
    smoothing: float = _GROUP.get("surface.smoothing").default
    min_cluster: int = _GROUP.get("surface.min_cluster").default

    def __post_init__(self):
        for f in fields(self):
            object.__setattr__(self, f.name, _GROUP.validate(f"surface.{f.name}", getattr(self, f.name)))

    @classmethod
    def from_values(cls, values: Mapping[str, Any]) -> "SurfaceSettings":
        """From ``{'surface.iso': 0.5, ...}`` (e.g. ROS parameters); missing keys keep their defaults."""
        kwargs = {}
        for key, value in values.items():
            _GROUP.get(key)  # unknown key -> SettingError with a suggestion
            kwargs[key.removeprefix("surface.")] = value
        return cls(**kwargs)


@dataclass(frozen=True)
class SurfaceMesh:
    """A closed, outward-oriented triangle mesh of the water (counter-clockwise seen from outside).

    vertices (V,3) float32 [m]; triangles (T,3) uint32; normals (V,3) float32 unit, outward;
    water (N,) bool: which input particles belong to a water body (the rest is spray);
    grid_shape: field grid points per axis; cell_size [m]; stage_s: wall seconds per stage.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    normals: np.ndarray
    water: np.ndarray
    grid_shape: tuple
    cell_size: float
    stage_s: dict

    def volume(self) -> float:
        """Enclosed volume [m^3] by the divergence theorem: sum over triangles of v0 . (v1 x v2) / 6."""
        v = self.vertices.astype(np.float64)
        a, b, c = v[self.triangles[:, 0]], v[self.triangles[:, 1]], v[self.triangles[:, 2]]
        return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)

    def is_closed(self) -> bool:
        """True if every edge is shared by exactly two triangles, traversed once in each direction."""
        t = self.triangles.astype(np.int64)
        if t.shape[0] == 0:
            return False
        directed = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
        n = max(int(t.max()) + 1, 1)
        forward = directed[:, 0] * n + directed[:, 1]
        backward = directed[:, 1] * n + directed[:, 0]
        forward.sort()
        backward.sort()
        once = forward.size == np.unique(forward).size
        return bool(once and np.array_equal(forward, backward))


def water_mask(positions: np.ndarray, radius: float, min_cluster: int) -> np.ndarray:
    """(N,) bool: True for particles in clusters of at least ``min_cluster`` particles.

    Cells of ``radius`` [m]; occupied cells that touch (26-connectivity) are one cluster. Only the
    occupied cells are stored (sorted keys + connected components), so far-flung spray costs no memory.
    """
    n = positions.shape[0]
    if n == 0:
        return np.zeros(0, bool)
    span = np.floor((positions.max(axis=0) - positions.min(axis=0)) / radius) + 3
    if float(np.prod(span)) > 2.0 ** 62:
        raise ValueError(f"positions: the particles span {span} cells of {radius:g} m; coordinates are broken")
    cells = np.floor((positions - positions.min(axis=0)) / radius).astype(np.int64) + 1  # +1: no wrap-around
    dims = cells.max(axis=0) + 2
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    occupied, cell_of, count = np.unique(keys, return_inverse=True, return_counts=True)
    rows, cols = [np.arange(occupied.size)], [np.arange(occupied.size)]
    for dx, dy, dz in _FORWARD_NEIGHBOURS:
        target = occupied + (dx * dims[1] + dy) * dims[2] + dz
        at = np.minimum(np.searchsorted(occupied, target), occupied.size - 1)
        hit = occupied[at] == target
        rows.append(np.nonzero(hit)[0])
        cols.append(at[hit])
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    graph = coo_matrix((np.ones(rows.size, np.int8), (rows, cols)), shape=(occupied.size, occupied.size))
    _, label = connected_components(graph, directed=False)
    particles_per_cluster = np.bincount(label, weights=count)
    return particles_per_cluster[label[cell_of]] >= min_cluster


# Half of the 26 neighbour offsets (the other half is the same edges reversed).
_FORWARD_NEIGHBOURS = [(dx, dy, dz) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)
                       if (dx, dy, dz) > (0, 0, 0)]


def rest_kernel_sum(smoothing: float) -> float:
    """n0 = sum of k(r / R) over a full cubic lattice of unit spacing, R = ``smoothing`` spacings."""
    m = int(math.ceil(smoothing))
    ax = np.arange(-m, m + 1, dtype=np.float64)
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    q = np.maximum(1.0 - (x * x + y * y + z * z) / smoothing ** 2, 0.0)
    return float((q ** 3).sum())


def reconstruct_surface(positions: np.ndarray, particle_spacing: float,
                        settings: SurfaceSettings | Mapping[str, Any] | None = None) -> SurfaceMesh | None:
    """The water surface of ``positions`` (N,3) [m] for particles ``particle_spacing`` [m] apart.

    settings: SurfaceSettings, or a mapping {'surface.iso': ..., ...} (validated the same way).
    Returns None when there is nothing to mesh: no particles, only spray, or no point above the iso level.
    Non-finite positions are ignored (treated as spray).
    """
    if settings is None:
        settings = SurfaceSettings()
    elif not isinstance(settings, SurfaceSettings):
        settings = SurfaceSettings.from_values(settings)
    positions = np.asarray(positions)
    if positions.ndim != 2 or positions.shape[1] != 3 or not np.issubdtype(positions.dtype, np.number):
        raise ValueError(f"positions: expected an (N, 3) array of numbers, got shape {positions.shape} "
                         f"of {positions.dtype}")
    if isinstance(particle_spacing, bool) or not isinstance(particle_spacing, (int, float, np.number)) \
            or not math.isfinite(particle_spacing) or particle_spacing <= 0:
        raise ValueError(f"particle_spacing: expected a finite number > 0 [m], got {particle_spacing!r}")
    spacing = float(particle_spacing)
    radius = settings.smoothing * spacing
    cell = spacing / settings.resolution
    stage = {}

    t0 = time.perf_counter()
    points = positions.astype(np.float64)
    water = np.zeros(points.shape[0], bool)
    finite = np.isfinite(points).all(axis=1)
    water[finite] = water_mask(points[finite], radius, settings.min_cluster)
    points = points[water]
    stage["clusters"] = time.perf_counter() - t0
    if points.shape[0] == 0:
        return None

    t0 = time.perf_counter()
    margin = radius + cell  # the outermost grid points are out of every kernel: phi = 0 there
    origin = points.min(axis=0) - margin
    shape = np.floor((points.max(axis=0) + margin - origin) / cell).astype(np.int64) + 2
    if float(np.prod(shape.astype(np.float64))) > MAX_GRID_POINTS:
        raise ValueError(f"surface.resolution: a grid of {tuple(shape)} points is too large "
                         f"(at most {MAX_GRID_POINTS:.0e}); lower surface.resolution")
    field = np.zeros(tuple(shape), np.float32)  # calloc: only the pages the splat touches are allocated
    active = np.zeros(tuple((shape - 2) // BLOCK + 1), np.bool_)
    _splat(points, origin, cell, radius, field, active, BLOCK)
    stage["splat"] = time.perf_counter() - t0

    mesh = mesh_field(field, settings.iso * rest_kernel_sum(settings.smoothing), active, stage)
    if mesh is None:
        return None
    vertices, triangles, normals = mesh
    vertices = (origin + cell * vertices).astype(np.float32)
    return SurfaceMesh(vertices, triangles, normals.astype(np.float32), water, tuple(int(s) for s in shape),
                       cell, stage)


def load_kernels() -> None:
    """Load the numba kernels from the compile cache (compiling them into it the first time) by meshing
    a 4 x 4 x 4 lattice: done before the first cloud, not while clouds come."""
    reconstruct_surface(np.indices((4, 4, 4)).reshape(3, -1).T.astype(np.float32), 1.0)


def mesh_field(field: np.ndarray, level: float, active: np.ndarray | None = None, stage: dict | None = None):
    """The iso-surface field = ``level`` of a grid ``field`` that is larger inside, welded into one mesh.

    active: bool per BLOCK^3-cube block (blocks not marked are skipped); None: every block.
    Returns (vertices (V,3) in grid-index units, triangles (T,3) uint32 counter-clockwise seen from
    outside, unit outward normals (V,3)), or None if the level is crossed nowhere. ``stage`` gets the
    wall seconds of 'march' and 'weld'.
    """
    stage = {} if stage is None else stage
    if active is None:
        active = np.ones(tuple((np.array(field.shape) - 2) // BLOCK + 1), np.bool_)
    nudge = 1e-3 * abs(level)
    t0 = time.perf_counter()
    keys, triangles, inner = _march_blocks(field, active, level, nudge)
    stage["march"] = time.perf_counter() - t0
    if triangles.shape[0] == 0:
        return None
    t0 = time.perf_counter()
    unique_keys, vertex_of = np.unique(keys, return_inverse=True)
    vertices, normals = _place_vertices(unique_keys, field, level, nudge, inner)
    triangles = vertex_of.reshape(-1)[triangles].astype(np.uint32)
    stage["weld"] = time.perf_counter() - t0
    return vertices, triangles, normals


@njit(cache=True, nogil=True)
def _splat(points, origin, cell, radius, field, active, block):
    """field[i,j,k] += (1 - r^2/R^2)^3 for every grid point within R of each particle (Zhu & Bridson 2005);
    marks active[b] for every marching-cubes block holding a cube with a corner in some particle's support."""
    nx, ny, nz = field.shape
    reach = radius / cell  # [cells]
    wz = np.empty(int(2.0 * reach) + 3)  # (dz / R)^2 along the particle's column
    for p in range(points.shape[0]):
        gx = (points[p, 0] - origin[0]) / cell
        gy = (points[p, 1] - origin[1]) / cell
        gz = (points[p, 2] - origin[2]) / cell
        x0, x1 = max(int(math.ceil(gx - reach)), 0), min(int(math.floor(gx + reach)), nx - 1)
        y0, y1 = max(int(math.ceil(gy - reach)), 0), min(int(math.floor(gy + reach)), ny - 1)
        z0, z1 = max(int(math.ceil(gz - reach)), 0), min(int(math.floor(gz + reach)), nz - 1)
        for k in range(z0, z1 + 1):
            wz[k - z0] = ((k - gz) / reach) ** 2
        for i in range(x0, x1 + 1):
            wx = ((i - gx) / reach) ** 2
            for j in range(y0, y1 + 1):
                rest = 1.0 - wx - ((j - gy) / reach) ** 2
                if rest <= 0.0:
                    continue
                row = field[i, j]
                for k in range(z0, z1 + 1):
                    q = rest - wz[k - z0]
                    if q > 0.0:
                        row[k] += q * q * q
        # A cube (lower corner c) has a corner in the support if c in [lo - 1, hi] on every axis.
        for bi in range(max(x0 - 1, 0) // block, min(x1 // block, active.shape[0] - 1) + 1):
            for bj in range(max(y0 - 1, 0) // block, min(y1 // block, active.shape[1] - 1) + 1):
                for bk in range(max(z0 - 1, 0) // block, min(z1 // block, active.shape[2] - 1) + 1):
                    active[bi, bj, bk] = True


def _march_blocks(field: np.ndarray, active: np.ndarray, level: float, nudge: float):
    """Marching cubes over each active block (its cubes only, so every cube is meshed once).

    Returns a key per output vertex, the triangles (T,3) as indices into those keys (wound
    counter-clockwise seen from outside), and the grid-index positions (M,3) of the inner vertices.
    A vertex on a grid edge gets the edge's key ((i*ny + j)*nz + k)*3 + axis, shared by the blocks on
    both sides; an inner vertex (MC33 adds one inside some cubes, Lewiner et al. 2003) belongs to one
    cube only and gets the key 3*nx*ny*nz + its row in the positions.
    """
    nx, ny, nz = field.shape
    verts, origins, triangles, count = [], [], [], 0
    for lo in np.argwhere(active) * BLOCK:
        shape = tuple(np.minimum(lo + BLOCK + 1, field.shape) - lo)
        if min(shape) < 2:
            continue
        sub, crossing = np.empty(shape, np.float32), np.empty(shape, np.bool_)
        if not _copy_block(field, lo[0], lo[1], lo[2], level, nudge, sub, crossing):
            continue
        # 'ascent' keeps the raw Lewiner winding, which is counter-clockwise outside for a field
        # that is larger inside (checked by the positive volume in tests/test_surface.py).
        v, faces, _, _ = marching_cubes(sub, level, gradient_direction="ascent", mask=crossing)
        verts.append(v)
        origins.append(np.broadcast_to(lo, v.shape))
        triangles.append(faces + count)
        count += v.shape[0]
    if not verts:
        return np.zeros(0, np.int64), np.zeros((0, 3), np.int64), np.zeros((0, 3))
    verts = np.concatenate(verts).astype(np.float64)
    origins = np.concatenate(origins)
    # An edge vertex has integer coordinates but along its edge, where it is at least ~1e-4 cells
    # from an integer (thanks to the nudge); its edge starts at the floor there.
    off_grid = verts != np.round(verts)
    on_edge = off_grid.sum(axis=1) == 1
    axis = np.argmax(off_grid, axis=1)
    start = np.round(verts).astype(np.int64)
    rows = np.arange(verts.shape[0])
    start[rows, axis] = np.floor(verts[rows, axis]).astype(np.int64)
    start += origins
    keys = ((start[:, 0] * ny + start[:, 1]) * nz + start[:, 2]) * 3 + axis
    inner = verts[~on_edge] + origins[~on_edge]
    keys[~on_edge] = 3 * nx * ny * nz + np.arange(inner.shape[0])
    return keys, np.concatenate(triangles), inner


@njit(cache=True, nogil=True)
def _copy_block(field, i0, j0, k0, level, nudge, out, crossing):
    """Copy field[i0:, j0:, k0:] into ``out`` with values near the level nudged (``_nudge``), and mark in
    ``crossing`` the cubes with corners on both sides of the level: True at both their lower and upper
    corner, as marching_cubes' mask gates a cube by one of them (0.26 by the upper one, undocumented).
    Returns False if no cube crosses (the block holds no surface)."""
    n0, n1, n2 = out.shape
    above = np.empty(out.shape, np.uint8)
    for i in range(n0):
        for j in range(n1):
            for k in range(n2):
                value = _nudge(field[i0 + i, j0 + j, k0 + k], level, nudge)
                out[i, j, k] = value
                above[i, j, k] = value > level
    crossing[:] = False
    found = False
    for i in range(n0 - 1):
        for j in range(n1 - 1):
            for k in range(n2 - 1):
                corners = (above[i, j, k] + above[i + 1, j, k] + above[i, j + 1, k] + above[i + 1, j + 1, k]
                           + above[i, j, k + 1] + above[i + 1, j, k + 1] + above[i, j + 1, k + 1]
                           + above[i + 1, j + 1, k + 1])
                if 0 < corners < 8:
                    crossing[i, j, k] = crossing[i + 1, j + 1, k + 1] = found = True
    return found


@njit(cache=True, nogil=True)
def _place_vertices(keys, field, level, nudge, inner):
    """Grid-index positions (V,3) of the vertices with ``keys`` (see ``_march_blocks``) and their unit
    outward normals -grad(phi). An edge vertex is placed by linear interpolation of the field along its
    edge, so both blocks of a shared edge agree exactly; an inner vertex keeps its position. The gradient
    is the trilinear interpolation of central differences at the grid points around the vertex."""
    nx, ny, nz = field.shape
    positions = np.empty((keys.shape[0], 3))
    normals = np.empty((keys.shape[0], 3))
    base = 3 * nx * ny * nz
    for v in range(keys.shape[0]):
        if keys[v] >= base:
            positions[v] = inner[keys[v] - base]
        else:
            axis = keys[v] % 3
            flat = keys[v] // 3
            start = (flat // (ny * nz), (flat // nz) % ny, flat % nz)
            end = (start[0] + (axis == 0), start[1] + (axis == 1), start[2] + (axis == 2))
            f0 = _nudge(field[start[0], start[1], start[2]], level, nudge)
            f1 = _nudge(field[end[0], end[1], end[2]], level, nudge)
            t = (level - f0) / (f1 - f0)
            for a in range(3):
                positions[v, a] = start[a] + (t if a == axis else 0.0)
        _outward_normal(field, positions[v], normals[v])
    return positions, normals


@njit(cache=True, nogil=True)
def _outward_normal(field, at, out):
    """out = -grad(field) / |grad(field)| at grid-index point ``at``, trilinear in the corner gradients."""
    i0 = min(int(math.floor(at[0])), field.shape[0] - 2)
    j0 = min(int(math.floor(at[1])), field.shape[1] - 2)
    k0 = min(int(math.floor(at[2])), field.shape[2] - 2)
    fx, fy, fz = at[0] - i0, at[1] - j0, at[2] - k0
    out[:] = 0.0
    for c in range(8):
        di, dj, dk = c & 1, c >> 1 & 1, c >> 2 & 1
        w = (fx if di else 1.0 - fx) * (fy if dj else 1.0 - fy) * (fz if dk else 1.0 - fz)
        if w == 0.0:
            continue
        for a in range(3):
            out[a] -= w * _difference(field, i0 + di, j0 + dj, k0 + dk, a)
    length = max(math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2), 1e-30)
    for a in range(3):
        out[a] /= length


@njit(cache=True, inline="always")
def _nudge(value, level, nudge):
    """Move a value within ``nudge`` of ``level`` to level +- nudge (same side): no vertex then falls
    within ~1e-4 cells of a grid point, so every vertex names exactly one grid edge."""
    if abs(value - level) < nudge:
        return level + nudge if value >= level else level - nudge
    return value


@njit(cache=True, inline="always")
def _difference(field, i, j, k, a):
    """Central difference of ``field`` along axis ``a`` at grid point (i, j, k), one-sided at the border."""
    n = field.shape[a]
    c = (i, j, k)[a]
    lo, hi = max(c - 1, 0), min(c + 1, n - 1)
    if a == 0:
        return (field[hi, j, k] - field[lo, j, k]) / (hi - lo)
    if a == 1:
        return (field[i, hi, k] - field[i, lo, k]) / (hi - lo)
    return (field[i, j, hi] - field[i, j, lo]) / (hi - lo)
