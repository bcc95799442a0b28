"""Uniform-grid neighbour search (Ihmsen et al. 2014, sec. 4.1; Green 2010 "Particle Simulation using CUDA").

Cells are one support radius wide divided by ``reach`` (1 or 2), so every neighbour of a particle
lies within ``reach`` cells of its own on each axis. Particles are sorted by cell, and by x within a
cell, and the caller reorders its particle arrays into that order, so a neighbour loop streams through
memory: the cells of one (y, z) row are contiguous and are read as one span in ascending x (the density
pass stops a row's walk past the reach in x). With half-width cells (reach 2) and rows skipped when their
slab lies farther than the support, a particle examines about 45 % fewer candidates than with the 27
full cells.

The sort touches only occupied cells, so its cost is O(N + M log M) for M occupied cells, whatever
the domain's size (a tall fountain domain is mostly empty). The cell table holds (begin, end) per
cell such that a row's span is two loads: begin[x] is the begin of the first occupied cell in
x..x+2 reach of its row, end[x] the end of the last one in x-2 reach..x, so (begin[cx - reach],
end[cx + reach]) is exactly the span of cells cx-reach..cx+reach (empty when it starts at or past its
end). Each occupied cell writes those windows and clears them at the next sort; rows are padded by
2 reach cells on each side in x, so windows never wrap into the next row and no lookup is clamped.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .kernels import LIGHT_PARALLEL_MIN, slot


@njit(cache=True, inline="always")
def cell_of_point(x, y, z, lo, inv_cell, dims, pad):
    """Clamped cell coordinates of a point (x clamped to the unpadded cells pad..dims[0]-1-pad)."""
    cx = int(math.floor((x - lo[0]) * inv_cell))
    cy = int(math.floor((y - lo[1]) * inv_cell))
    cz = int(math.floor((z - lo[2]) * inv_cell))
    cx = min(max(cx, pad), dims[0] - 1 - pad)
    cy = min(max(cy, 0), dims[1] - 1)
    cz = min(max(cz, 0), dims[2] - 1)
    return cx, cy, cz


#: begin of an empty cell in the table: larger than any index, so min() over a row skips it
EMPTY = np.int32(2 ** 31 - 1)


@njit(cache=True, inline="always")
def row_span(span, dims, cx, cy, cz, reach):
    """Index range [start, end) of the sorted particles in cells (cx-reach..cx+reach, cy, cz)
    (start >= end when they are all empty)."""
    base = dims[0] * (cy + dims[1] * cz)
    return span[base + cx - reach, 0], span[base + cx + reach, 1]


@njit(cache=True)
def first_at_or_after(sorted_cell, n, c):
    """First sorted slot whose cell is >= c (binary search; n if none)."""
    a, b = 0, n
    while a < b:
        m = (a + b) // 2
        if sorted_cell[m] < c:
            a = m + 1
        else:
            b = m
    return a


@njit(cache=True, inline="always")
def reach_cells(dims, reach):
    """How far apart in cell index two cells within ``reach`` cells of each other on every axis can lie:
    reach (dims_x dims_y + dims_x + 1) (the cells are numbered x fastest, then y, then z)."""
    return reach * (dims[0] * dims[1] + dims[0] + 1)


@njit(cache=True)
def balanced_runs(cell, n, phases, per_phase, gap, runs):
    """Cut the first n sorted particles (``cell`` their cells, ascending) into phases x per_phase runs of
    about n / (phases per_phase) each, cut between cells: runs[c] the first slot of run c, runs[-1] = n.
    Run c belongs to phase c mod phases, so the runs of one phase lie phases - 1 runs apart. A pass that
    takes a phase's runs at once is safe where the runs between two of them span more than ``gap`` cells
    (the first cell of the later run more than ``gap`` after the last cell of the earlier): a pass that
    touches cells up to d away in cell index (``reach_cells``) needs d for writes forward only, 2 d for
    reads and writes both ways. Returns the critical path, the largest run of each phase summed (the
    particles of the busiest worker), or -1 where the water is too thin for the cuts: then the runs
    are one, all of it (runs[1:] = n), so that a pass told to take them is still right."""
    total = phases * per_phase
    runs[0] = 0
    runs[total] = n
    for c in range(1, total):
        b = max((c * n) // total, runs[c - 1])
        while 0 < b < n and cell[b] == cell[b - 1]:
            b += 1
        runs[c] = b
    for c in range(total - phases):
        last, next_first = runs[c + 1], runs[c + phases]  # run c ends before last; run c + phases starts at next_first
        if 0 < last and next_first < n and cell[next_first] - cell[last - 1] <= gap:
            runs[1:] = n
            return -1
    cost = 0
    for phase in range(phases):
        most = 0
        for c in range(phase, total, phases):
            most = max(most, runs[c + 1] - runs[c])
        cost += most
    return cost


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
def _assign_cells(pos, n, lo, inv_cell, dims, pad, cell):
    if n < LIGHT_PARALLEL_MIN:
        for i in range(n):
            _assign_cell(pos, i, lo, inv_cell, dims, pad, cell)
    else:
        for i in prange(n):
            _assign_cell(pos, i, lo, inv_cell, dims, pad, cell)


@njit(cache=True, inline="always")
def _assign_cell(pos, i, lo, inv_cell, dims, pad, cell):
    cx, cy, cz = cell_of_point(pos[i, 0], pos[i, 1], pos[i, 2], lo, inv_cell, dims, pad)
    cell[i] = cx + dims[0] * (cy + dims[1] * cz)


@njit(cache=True)
def _sort_occupied(cell, n, span, occupied, m_prev, starts, window, order, sorted_cell):
    """Stable sort of the n points by cell, touching only occupied cells and their row windows:
    order[k] = index of the k-th point in cell order, and the table as in the module docstring.
    Returns the number of occupied cells, listed in ``occupied`` (cleared at the next call)."""
    for k in range(m_prev):
        c = occupied[k]
        for x in range(c - window, c + window + 1):
            span[x, 0] = EMPTY
            span[x, 1] = 0
    m = 0
    for i in range(n):  # count per cell in span[:, 1]; list each occupied cell once
        c = slot(cell[i])
        if span[c, 1] == 0:
            occupied[m] = c
            m += 1
        span[c, 1] += 1
    occupied[:m].sort()  # nearly in order already: last step's order, which the caller keeps
    starts[0] = 0
    for k in range(m):
        c = occupied[k]
        starts[k + 1] = starts[k] + span[c, 1]
        span[c, 1] = starts[k]  # cursor
    for i in range(n):
        c = cell[i]
        u = slot(c)
        k = span[u, 1]
        order[slot(k)] = i
        sorted_cell[slot(k)] = c
        span[u, 1] = k + 1
    for k in range(m - 1, -1, -1):  # nearest occupied cell at or after x wins
        c = occupied[k]
        for x in range(c - window, c + 1):
            span[x, 0] = starts[k]
    for k in range(m):  # nearest occupied cell at or before x wins
        c = occupied[k]
        for x in range(c, c + window + 1):
            span[x, 1] = starts[k + 1]
    return m


#: cells with more points than this are ordered by a merge sort, not an insertion sort (a clump of
#: coincident particles, or many binned into a border cell, must not cost O(k^2))
INSERTION_SORT_MAX = 32


@njit(cache=True, parallel=True)
def _order_cells_by_x(pos, m, starts, order):
    """Within each of the m occupied cells, put ``order`` in ascending x of its points, stably: an
    insertion sort (the caller keeps last step's order, so a cell is nearly in order already), a merge
    sort for a cell of more than INSERTION_SORT_MAX points. Serial below ``kernels.LIGHT_PARALLEL_MIN``
    points."""
    if starts[m] < LIGHT_PARALLEL_MIN:
        for k in range(m):
            _order_cell_by_x(pos, k, starts, order)
    else:
        for k in prange(m):
            _order_cell_by_x(pos, k, starts, order)


@njit(cache=True, inline="always")
def _order_cell_by_x(pos, k, starts, order):
    if starts[k + 1] - starts[k] > INSERTION_SORT_MAX:
        members = order[starts[k]:starts[k + 1]].copy()
        xs = np.empty(members.size)
        for a in range(members.size):
            xs[a] = pos[members[a], 0]
        order[starts[k]:starts[k + 1]] = members[np.argsort(xs, kind="mergesort")]
        return
    for a in range(starts[k] + 1, starts[k + 1]):
        o = order[a]
        x = pos[slot(o), 0]
        b = a - 1
        while b >= starts[k] and pos[slot(order[b]), 0] > x:
            order[b + 1] = order[b]
            b -= 1
        order[b + 1] = o


def choose_reach(lo, hi, support: float, particles: int) -> int:
    """2 (half-width cells: fewer candidates) when that grid has at most 8 cells per particle, else 1.

    The sort does not depend on the cell count, but the lookups do: in a mostly empty domain (a long
    dam-break tank, a tall fountain) the 8x larger cell table of half-width cells misses the cache,
    and with each fluid pair visited once (density.py) the finer cells save little. Measured at 1
    thread (2026-12-14): the 32k peer dam break 25.5 vs 30.3 ms per step at reach 1 vs 2, the
    fountain 2.3 vs 2.5; the 3.4k hydrostatic tank (this rule picks 2) 4.6 vs 4.9 at reach 2 vs 1.
    """
    cells = np.prod(np.ceil((np.asarray(hi, float) - np.asarray(lo, float)) / (0.5 * support)))
    return 2 if cells <= 8 * max(particles, 1) else 1


@njit(cache=True)
def _row_slots(occupied, m, starts, dims, out):
    """out[y + dims[1] z] = [first, end) sorted slots of the row of cells (y, z), all its cells in
    ascending x ((0, 0) for an empty row), from a sort's m occupied cells (ascending) and their first
    slots."""
    out[:, :] = 0
    for k in range(m):
        row = occupied[k] // dims[0]
        if out[row, 1] == 0:
            out[row, 0] = starts[k]
        out[row, 1] = starts[k + 1]


@njit(cache=True, inline="always")
def first_x_at_or_after(pos, s, e, x):
    """First slot in s..e-1 of a row (ascending x) whose x is >= x (binary search; e if none)."""
    while s < e:
        m = (s + e) // 2
        if pos[slot(m), 0] < x:
            s = m + 1
        else:
            e = m
    return s


class UniformGrid:
    """Cell bookkeeping for up to ``capacity`` points in the box [lo, hi] with cells of ``cell_size`` [m]
    (the search radius divided by ``reach``).

    After ``sort(pos, n)``: ``order`` maps sorted slot -> original index, ``cell`` holds the cell of
    each sorted slot (ascending), and ``row_span(span, dims, ...)`` gives the sorted range of a row of
    cells. ``dims`` includes the x padding: cell x indices run pad..dims[0]-1-pad.
    """

    def __init__(self, lo, hi, cell_size: float, capacity: int, reach: int = 1):
        self.reach = int(reach)
        self.pad = 2 * self.reach
        self.cell_size = float(cell_size)
        self.inv_cell = 1.0 / self.cell_size
        self.lo = np.asarray(lo, dtype=np.float64).copy()
        self.hi = np.asarray(hi, dtype=np.float64)
        self.dims = np.maximum(1, np.ceil((self.hi - self.lo) * self.inv_cell)).astype(np.int64)
        self.dims[0] += 2 * self.pad
        self.lo[0] -= self.pad * self.cell_size
        self.span = np.zeros((int(np.prod(self.dims)), 2), dtype=np.int32)
        self.span[:, 0] = EMPTY
        self.occupied_count = 0
        self._sorts = 0  # sorts so far (``row_slots`` is built once per sort)
        self._rows = np.zeros((int(self.dims[1] * self.dims[2]), 2), dtype=np.int32)
        self._rows_sort = -1
        self._occupied = np.zeros(0, dtype=np.int64)
        self._unsorted_cell = np.zeros(0, dtype=np.int64)
        self.order = np.zeros(0, dtype=np.int64)
        self.cell = np.zeros(0, dtype=np.int64)
        self.reserve(capacity)

    @property
    def cell_count(self) -> int:
        """Cells of the domain (without the padding)."""
        return (int(self.dims[0]) - 2 * self.pad) * int(self.dims[1]) * int(self.dims[2])

    def reserve(self, capacity: int) -> None:
        """Make room for ``capacity`` points (allocates only when growing)."""
        if capacity > self.order.shape[0]:
            occupied = np.zeros(capacity, dtype=np.int64)
            occupied[: self.occupied_count] = self._occupied[: self.occupied_count]
            self._occupied = occupied
            self._starts = np.zeros(capacity + 1, dtype=np.int32)
            self._unsorted_cell = np.zeros(capacity, dtype=np.int64)
            self.order = np.zeros(capacity, dtype=np.int64)
            self.cell = np.zeros(capacity, dtype=np.int64)

    def sort(self, pos: np.ndarray, n: int) -> np.ndarray:
        """Bin the first ``n`` points and return ``order[:n]`` (sorted slot -> original index): by cell,
        and within a cell by x, so the span of a row of cells is in ascending x."""
        self.reserve(n)
        _assign_cells(pos, n, self.lo, self.inv_cell, self.dims, self.pad, self._unsorted_cell)
        self.occupied_count = _sort_occupied(self._unsorted_cell, n, self.span, self._occupied, self.occupied_count,
                                             self._starts, self.pad, self.order, self.cell)
        _order_cells_by_x(pos, self.occupied_count, self._starts, self.order)
        self._sorts += 1
        return self.order[:n]

    def occupied_cells(self) -> tuple[np.ndarray, int, np.ndarray]:
        """(occupied, m, starts) of the last sort: its m occupied cells in sorted order, occupied[:m], and
        their first sorted slots, starts[:m + 1] (starts[m] = n)."""
        return self._occupied, self.occupied_count, self._starts

    def row_slots(self) -> np.ndarray:
        """(rows, 2) int32: each row of cells' sorted slots [first, end) after the last sort (row y + dims[1] z;
        (0, 0) when empty), built on the first call after each sort: a search past the support radius walks
        whole rows by x (``simulation._unseen_step``), where the cell table would cost a lookup per window."""
        if self._rows_sort != self._sorts:
            _row_slots(self._occupied, self.occupied_count, self._starts, self.dims, self._rows)
            self._rows_sort = self._sorts
        return self._rows
