"""Uniform-grid neighbour search (Ihmsen et al. 2014, sec. 4.1; Green 2010 "Particle Simulation using CUDA").

Cells are one support radius wide divided by ``reach`` (1 or 2), so every neighbour of a particle
lies within ``reach`` cells of its own on each axis. Particles are counting-sorted by cell (stable,
O(N + cells)), and the caller reorders its particle arrays into that order, so a neighbour loop
streams through memory: the cells of one (y, z) row are contiguous and are read as one span. With
half-width cells (reach 2) and rows skipped when their slab lies farther than the support, a
particle examines about 45 % fewer candidates than with the 27 full cells.

Particles outside the grid are put in the nearest border cell. Clamping a cell coordinate is
monotone and never increases the difference of two coordinates, so two particles closer than one
cell still land in adjacent cells: the search stays exact, only slower, out there.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange


@njit(cache=True, inline="always")
def cell_of_point(x, y, z, lo, inv_cell, dims):
    """Clamped cell coordinates of a point."""
    cx = int(math.floor((x - lo[0]) * inv_cell))
    cy = int(math.floor((y - lo[1]) * inv_cell))
    cz = int(math.floor((z - lo[2]) * inv_cell))
    cx = min(max(cx, 0), dims[0] - 1)
    cy = min(max(cy, 0), dims[1] - 1)
    cz = min(max(cz, 0), dims[2] - 1)
    return cx, cy, cz


@njit(cache=True, inline="always")
def row_span(cell_start, dims, cx, cy, cz, reach):
    """Index range [start, end) of the sorted particles in cells (cx-reach..cx+reach, cy, cz)."""
    x0 = max(cx - reach, 0)
    x1 = min(cx + reach, dims[0] - 1)
    base = dims[0] * (cy + dims[1] * cz)
    return cell_start[base + x0], cell_start[base + x1 + 1]


@njit(cache=True, inline="always")
def slab_gap(coord, c, lo, cell, count):
    """Distance from ``coord`` to the slab of cell index c along one axis (0 inside). Border slabs
    extend to infinity outward, since particles outside the grid are binned there."""
    below = lo + c * cell
    above = below + cell
    if c == 0:
        below = -np.inf
    if c == count - 1:
        above = np.inf
    if coord < below:
        return below - coord
    if coord > above:
        return coord - above
    return 0.0


@njit(cache=True, parallel=True)
def _assign_cells(pos, n, lo, inv_cell, dims, cell):
    for i in prange(n):
        cx, cy, cz = cell_of_point(pos[i, 0], pos[i, 1], pos[i, 2], lo, inv_cell, dims)
        cell[i] = cx + dims[0] * (cy + dims[1] * cz)


@njit(cache=True)
def _counting_sort(cell, n, cell_start, cursor, order, sorted_cell):
    """Stable counting sort: order[k] = index of the k-th particle in cell order."""
    ncell = cursor.shape[0]
    cell_start[:] = 0
    for i in range(n):
        cell_start[cell[i] + 1] += 1
    for c in range(ncell):
        cell_start[c + 1] += cell_start[c]
    cursor[:] = cell_start[:ncell]
    for i in range(n):
        c = cell[i]
        k = cursor[c]
        order[k] = i
        sorted_cell[k] = c
        cursor[c] = k + 1


def choose_reach(lo, hi, support: float, particles: int) -> int:
    """2 (half-width cells: fewer candidates) when that grid has at most 8 cells per particle, else 1.

    Sorting costs O(cells) per step (prefix sum over every cell): in a mostly empty domain (a long
    dam-break tank, a tall fountain) the 8x more cells of half-width cells cost more than the ~20 %
    of the density pass they save (measured at 32k particles: 5.7 ms more sorting for 2.5 ms less
    density).
    """
    cells = np.prod(np.ceil((np.asarray(hi, float) - np.asarray(lo, float)) / (0.5 * support)))
    return 2 if cells <= 8 * max(particles, 1) else 1


class UniformGrid:
    """Cell bookkeeping for up to ``capacity`` points in the box [lo, hi] with cells of ``cell_size`` [m]
    (the search radius divided by ``reach``).

    After ``sort(pos, n)``: ``order`` maps sorted slot -> original index, ``cell`` holds the cell of
    each sorted slot, and ``cell_start[c]:cell_start[c+1]`` is cell c's span in the sorted arrays.
    """

    def __init__(self, lo, hi, cell_size: float, capacity: int, reach: int = 1):
        self.lo = np.asarray(lo, dtype=np.float64)
        self.hi = np.asarray(hi, dtype=np.float64)
        self.reach = int(reach)
        self.cell_size = float(cell_size)
        self.inv_cell = 1.0 / self.cell_size
        self.dims = np.maximum(1, np.ceil((self.hi - self.lo) * self.inv_cell)).astype(np.int64)
        ncell = int(np.prod(self.dims))
        self.cell_start = np.zeros(ncell + 1, dtype=np.int32)
        self._cursor = np.zeros(ncell, dtype=np.int32)
        self._unsorted_cell = np.zeros(0, dtype=np.int64)
        self.order = np.zeros(0, dtype=np.int64)
        self.cell = np.zeros(0, dtype=np.int64)
        self.reserve(capacity)

    @property
    def cell_count(self) -> int:
        return self._cursor.shape[0]

    def reserve(self, capacity: int) -> None:
        """Make room for ``capacity`` points (allocates only when growing)."""
        if capacity > self.order.shape[0]:
            self._unsorted_cell = np.zeros(capacity, dtype=np.int64)
            self.order = np.zeros(capacity, dtype=np.int64)
            self.cell = np.zeros(capacity, dtype=np.int64)

    def sort(self, pos: np.ndarray, n: int) -> np.ndarray:
        """Bin the first ``n`` points and return ``order[:n]`` (sorted slot -> original index)."""
        self.reserve(n)
        _assign_cells(pos, n, self.lo, self.inv_cell, self.dims, self._unsorted_cell)
        _counting_sort(self._unsorted_cell, n, self.cell_start, self._cursor, self.order, self.cell)
        return self.order[:n]
