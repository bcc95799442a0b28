"""Neighbour lists and density by summation, in one pass, shared by every solver and effect.

The grid gives candidates (27 cells, about 7x more than real neighbours at a support of two
spacings); this pass keeps the real ones in fixed-width per-particle lists, so every later pass of
the step (pressure, viscosity, solver iterations) loops over about 30 neighbours instead of about
200 candidates. Positions do not move between this pass and integration, so the lists stay exact.

Fluid pairs are visited once (Ihmsen et al. 2014, sec. 4.1's symmetry): particle i looks only
forward in cell order (its own cell after i, the cells after its own in its row, and the rows after
its own), and each pair found adds to both densities and both lists. That halves the distance tests
and kernel evaluations. Walls are not symmetric (no wall lists), so i tests every wall particle that
can lie within reach of its half cell (``boundary.half_cell_tables``: about 25 candidates for 6.5
wall neighbours on the fountain's basin water, where the grid's nine rows of wall cells around it,
each cut at the reach left in x, held 55; the density pass 1.49 -> 0.96 ms at 1 thread there, the peer
dam break's at 0.3 s 36.4 -> 30.2 ms: docs/speed.md, *Twenty-second session*).

rho_i = sum_j m_j W_ij (self included) + sum_b psi_b W_ib  (Akinci et al. 2012, eq. 6).
"""
from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit, prange

from .grid import balanced_runs, first_at_or_after, reach_cells, row_span, slab_gap
from .kernels import FASTMATH, LIGHT_PARALLEL_MIN, kernel_w, slot

#: candidates a row is tested in at once (the buffer of _slab_pairs; a longer row takes several)
ROW_CHUNK = 64


#: slab layouts of the pair pass on more than one thread (``_slab_plan`` chooses): slabs of cell layers
#: in z, slabs of rows in y, or runs of the sorted particles
SLABS_Z, SLABS_Y, SLABS_RUNS = 0, 1, 2


@njit(cache=True)
def _slab_plan(cell, n, dims, reach, layers, rows, workers, starts, runs):
    """Which slabs the pair pass deals to its ``workers`` threads: of SLABS_Z (slabs of ``layers``
    layers), SLABS_Y (slabs of ``rows`` rows) and SLABS_RUNS (``grid.balanced_runs``, where the water is deep
    enough for them), the one whose busiest worker, summed over the phases (the parallel pass's
    critical path), has the fewest particles, with the slabs dealt out as _density_and_lists deals them.
    Water lying flat (a basin, a dam break that has spread) fills few z slabs. Also fills starts[z], the
    first sorted slot of cell layer z (starts[dims[2]] = n), and ``runs``. One pass over the sorted
    cells that follows the row boundaries: 0.08 ms at 32,768 particles (a first version that divided
    per particle for its layer and row made the peer dam break's density stage slower, not faster)."""
    in_z = np.zeros(dims[2], dtype=np.int64)
    in_y = np.zeros(dims[1], dtype=np.int64)
    row = cell[0] // dims[0] if n > 0 else 0
    cy = row % dims[1]
    cz = row // dims[1]
    row_end = (row + 1) * dims[0]
    starts[: cz + 1] = 0
    for i in range(n):
        while cell[i] >= row_end:  # the next row
            row_end += dims[0]
            cy += 1
            if cy == dims[1]:
                cy = 0
                cz += 1
                starts[cz] = i
        in_z[cz] += 1
        in_y[cy] += 1
    starts[cz + 1:] = n
    costs = np.zeros(3, dtype=np.int64)
    load = np.zeros(workers, dtype=np.int64)
    for axis in range(2):
        counts = in_z if axis == SLABS_Z else in_y
        phases = 2 if axis == SLABS_Z else 3
        thick = layers if axis == SLABS_Z else rows
        for phase in range(phases):
            load[:] = 0
            for c in range(counts.size):
                s = c // thick
                if s % phases == phase:
                    load[(s // phases) % workers] += counts[c]
            costs[axis] += load.max()
    # forward pairs write only to slots after i, within reach_cells of its cell: runs a run apart are safe
    # where that run spans more than it
    costs[SLABS_RUNS] = balanced_runs(cell, n, 2, workers, reach_cells(dims, reach), runs)
    if costs[SLABS_RUNS] < 0:
        costs[SLABS_RUNS] = n * workers + 1  # too thin: more than any slab plan
    best = SLABS_Z
    for axis in (SLABS_Y, SLABS_RUNS):
        if costs[axis] < costs[best]:
            best = axis
    return best


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _density_and_lists(pos, mass, n, cell, span, dims, lo, cell_size, reach, h, kind, bpos, bpsi, bfirst,
                       bspans, brows, layers, workers, axis, starts, nbr, nbr_count, wnbr, wnbr_count, out):
    """Fill density out[:n] and the lists. Counts are the true neighbour counts; where one exceeds the
    list width only the first ``width`` were stored, and the caller widens the lists and calls again.

    ``axis`` SLABS_Z: threads take slabs of ``layers`` (>= reach) cell layers in z, even slabs first,
    then odd ones: a slab's forward pairs reach only into itself and the next slab, so no two threads
    write one row. The slabs span the occupied layers only, and each of the ``workers`` (numba's thread
    count) takes every workers-th slab of a phase: numba hands each thread one contiguous block of a
    prange, which gave one thread all of a tank's water and the other its empty top (2 threads: no
    faster than 1; interleaved: 1.8x on the peer dam break). With a single slab (one thread) each list
    comes out in ascending order.

    SLABS_Y: slabs of ``layers`` (>= reach) rows in y through all layers, in three phases (slab s in
    phase s mod 3): forward pairs reach ``reach`` rows to either side in y (the rows of the layers
    above run from -reach to +reach), so two slabs of one phase, three slabs apart, never write one row.
    A slab is one run of sorted slots per layer (``starts``: the layers' first slots). For water lying
    flat, as in the fountain's basin (``_slab_plan`` chooses).

    SLABS_RUNS: ``starts`` holds 2 ``workers`` + 1 cuts of the sorted slots (``grid.balanced_runs``); worker w
    takes run 2 w, then, in the second phase, run 2 w + 1. The cuts fall where the particles do, not on
    the layers, so each worker gets as many particles in each phase (the peer dam break's layers are
    uneven: the pass alone on its state at 0.5 s took 4.57-4.88 ms on z slabs, 3.92-4.02 in runs;
    docs/speed.md, *Twenty-eighth session*).
    """
    self_w = kernel_w(0.0, h, kind)
    if n < LIGHT_PARALLEL_MIN:
        for i in range(n):
            nbr_count[i] = 0
            out[i] = mass[i] * self_w
    else:
        for i in prange(n):
            nbr_count[i] = 0
            out[i] = mass[i] * self_w
    if n == 0:
        return
    plane = dims[0] * dims[1]
    if axis == SLABS_RUNS:
        for phase in range(2):
            for worker in prange(workers):
                c = 2 * worker + phase
                if starts[c] < starts[c + 1]:
                    _slab_pairs(pos, mass, n, cell, span, dims, lo, cell_size, reach, h, kind, bpos, bpsi, bfirst,
                                bspans, brows, nbr, nbr_count, wnbr, wnbr_count, out, starts[c], starts[c + 1])
        return
    if axis == SLABS_Y:
        z_first = cell[0] // plane
        z_last = cell[n - 1] // plane
        slabs = (dims[1] + layers - 1) // layers
        for phase in range(3):
            for worker in prange(workers):
                for s in range(phase + 3 * worker, slabs, 3 * workers):
                    y0 = s * layers
                    y1 = min(y0 + layers, dims[1])
                    for z in range(z_first, z_last + 1):
                        a, b = starts[z], starts[z + 1]
                        if a == b:
                            continue
                        first = a + first_at_or_after(cell[a:b], b - a, z * plane + y0 * dims[0])
                        last = a + first_at_or_after(cell[a:b], b - a, z * plane + y1 * dims[0])
                        if first < last:
                            _slab_pairs(pos, mass, n, cell, span, dims, lo, cell_size, reach, h, kind, bpos, bpsi,
                                        bfirst, bspans, brows, nbr, nbr_count, wnbr, wnbr_count, out, first, last)
        return
    # the slab pairs (2 p, 2 p + 1) that hold occupied layers (cells are sorted, z slowest); slabs stay
    # on the same grid of layers whatever is occupied, so the summation order does not shift
    pair_first = cell[0] // plane // (2 * layers)
    pairs = cell[n - 1] // plane // (2 * layers) - pair_first + 1
    for phase in range(2):
        for worker in prange(workers):
            for pair in range(worker, pairs, workers):
                z0 = (2 * (pair_first + pair) + phase) * layers
                z1 = min(z0 + layers, dims[2])
                _slab_pairs(pos, mass, n, cell, span, dims, lo, cell_size, reach, h, kind, bpos, bpsi, bfirst,
                            bspans, brows, nbr, nbr_count, wnbr, wnbr_count, out,
                            first_at_or_after(cell, n, z0 * plane), first_at_or_after(cell, n, z1 * plane))


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _row_hits(p, s, e, xi, yi, zi, x_end, h2, found, found_r2):
    """Test the candidates p[s:e] of a row (ascending x) before x_end, at most ROW_CHUNK of them, without
    a branch on the test: the first ``hits`` slots of found / found_r2 get the index and squared
    distance of those within the support. Returns (hits, next, end): the row goes on at next while
    next < end (end is cut to the first candidate past x_end)."""
    stop = min(e, s + ROW_CHUNK)
    m = 0
    for j in range(s, stop):
        u = slot(j)
        if p[u, 0] >= x_end:
            return m, j, j
        d0 = xi - p[u, 0]
        d1 = yi - p[u, 1]
        d2 = zi - p[u, 2]
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        found[m] = j
        found_r2[m] = r2
        m += 1 if r2 < h2 else 0
    return m, stop, e


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _list_hits(p, rows, s, e, xi, yi, zi, h2, found, found_r2):
    """``_row_hits`` for the candidates p[rows[s:e]] (at most ROW_CHUNK of them, in no order of x):
    the first ``hits`` slots of found / found_r2 get the candidate and its squared distance for those
    within the support. Returns (hits, next)."""
    stop = min(e, s + ROW_CHUNK)
    m = 0
    for k in range(s, stop):
        b = rows[slot(k)]
        u = slot(b)
        d0 = xi - p[u, 0]
        d1 = yi - p[u, 1]
        d2 = zi - p[u, 2]
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        found[m] = b
        found_r2[m] = r2
        m += 1 if r2 < h2 else 0
    return m, stop


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _slab_pairs(pos, mass, n, cell, span, dims, lo, cell_size, reach, h, kind, bpos, bpsi, bfirst, bspans, brows,
                nbr, nbr_count, wnbr, wnbr_count, out, first, last):
    """The pairs of particles first..last-1 (one slab) with their forward fluid candidates, then with the
    wall candidates of each one's half cell (``bfirst``, ``bspans``, ``brows``: ``boundary.half_cell_tables``;
    a wall row comes out in ascending order, as the grid's rows of wall cells gave it).

    A row's fluid is in ascending x (grid.py), so a row's walk stops at the
    first candidate past the reach left in x, xi + sqrt(h^2 - gy^2 - gz^2). It starts at the row's
    first candidate: on moving water a loop that first skipped those left of xi - sqrt(...) ended
    where the branch predictor missed it once per row, and took longer than testing them (the
    fountain's pass 1.59-2.05 -> 1.36-1.61 ms at 1 thread; only a lattice at rest, whose skips repeat, was
    faster with it: docs/speed.md, seventh session). Each row is walked in two loops: the first tests
    distances and keeps the neighbours in a small buffer without a branch on the test (``found +=
    r2 < h2``), the second evaluates the kernel and writes the lists for the neighbours only. One loop
    that branched on each test mispredicted a third of them: the peer dam break's pass took 17.1 ms in
    one loop against 13.0 in two at one thread (docs/speed.md, fifth session)."""
    width = nbr.shape[1]
    wwidth = wnbr.shape[1]
    h2 = h * h
    margin = 1e-9 * h
    plane = dims[0] * dims[1]
    found = np.empty(ROW_CHUNK, dtype=np.int64)
    found_r2 = np.empty(ROW_CHUNK)
    for i in range(first, last):
        c = cell[i]
        cx = c % dims[0]
        cy = (c // dims[0]) % dims[1]
        cz = c // plane
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        mi = mass[i]
        rho = 0.0
        k = nbr_count[i]
        kw = 0
        for dz in range(0, reach + 1):  # the forward rows: fluid pairs (i, j > i)
            z = cz + dz
            if z >= dims[2]:
                continue
            gz = slab_gap(zi, z, lo[2], cell_size, dims[2])
            for dy in range(-reach if dz > 0 else 0, reach + 1):
                y = cy + dy
                if y < 0 or y >= dims[1]:
                    continue
                gy = slab_gap(yi, y, lo[1], cell_size, dims[1])
                if gy * gy + gz * gz >= h2:
                    continue  # the whole row is out of reach
                # where the row leaves reach in x (the margin keeps rounding from cutting a neighbour off)
                x_end = xi + math.sqrt(h2 - gy * gy - gz * gz) + margin
                s, e = row_span(span, dims, cx, y, z, reach)
                if dz == 0 and dy == 0:
                    s = i + 1
                while s < e:
                    m, s, e = _row_hits(pos, s, e, xi, yi, zi, x_end, h2, found, found_r2)
                    for q in range(m):
                        j = found[q]
                        u = slot(j)
                        w = kernel_w(math.sqrt(found_r2[q]), h, kind)
                        rho += mass[u] * w
                        out[u] += mi * w
                        if k < width:
                            nbr[i, slot(k)] = j
                        k += 1
                        kj = nbr_count[u]
                        if kj < width:
                            nbr[u, slot(kj)] = i
                        nbr_count[u] = kj + 1
        half = bfirst[c]
        if half >= 0:  # walls within reach of the cell: test those its half cell can reach
            half += 1 if xi >= lo[0] + (cx + 0.5) * cell_size else 0
            half += 2 if yi >= lo[1] + (cy + 0.5) * cell_size else 0
            half += 4 if zi >= lo[2] + (cz + 0.5) * cell_size else 0
            s, e = bspans[half, 0], bspans[half, 1]
            while s < e:
                m, s = _list_hits(bpos, brows, s, e, xi, yi, zi, h2, found, found_r2)
                for q in range(m):
                    rho += bpsi[slot(found[q])] * kernel_w(math.sqrt(found_r2[q]), h, kind)
                    if kw < wwidth:
                        wnbr[i, kw] = found[q]
                    kw += 1
        out[i] += rho
        nbr_count[i] = k
        wnbr_count[i] = kw


class NeighbourLists:
    """Per-particle fluid and wall neighbour rows of the current step (``nbr[i, :nbr_count[i]]``)."""

    def __init__(self, capacity: int, support_factor: float):
        # Rows start a little wider than the neighbours at rest density (about 33 at a support of two
        # spacings), wall rows at half that (a particle on a flat wall has about 16); density() widens
        # them when a particle has more. Narrow rows keep the lists, walked by every later pass, small.
        expected = 4.0 / 3.0 * math.pi * support_factor ** 3
        self.width = int(math.ceil(1.2 * expected))
        self.wall_width = int(math.ceil(0.5 * expected))
        self.capacity = 0
        #: the longest fluid and wall rows of the last density pass (pairs.PairCache sizes its rows by them)
        self.fullest = 0
        self.fullest_wall = 0
        self._starts = np.zeros(0, dtype=np.int64)  # the cell layers' first sorted slots (SLABS_Y)
        self._runs = np.zeros(0, dtype=np.int64)  # the cuts of SLABS_RUNS
        self.nbr = np.zeros((0, self.width), dtype=np.int32)
        self.reserve(capacity)

    def reserve(self, capacity: int) -> None:
        if capacity > self.capacity:
            self.capacity = capacity
            self._alloc()

    def _alloc(self) -> None:
        self.nbr = np.zeros((self.capacity, self.width), dtype=np.int32)
        self.count = np.zeros(self.capacity, dtype=np.int32)
        self.wall_nbr = np.zeros((self.capacity, self.wall_width), dtype=np.int32)
        self.wall_count = np.zeros(self.capacity, dtype=np.int32)

    def slab_layout(self, grid, n: int, layers: int | None = None, axis: int | None = None) -> tuple[int, int, int]:
        """(thickness, workers, axis) of the density pass's slabs for ``grid``'s first n sorted particles
        (``density``'s ``layers`` and ``axis``; also fills the layers' starts that y slabs need and the
        cuts of the runs)."""
        workers = numba.get_num_threads()
        if layers is None:
            layers = int(grid.dims[2]) if workers == 1 else grid.reach
            rows = 2 * grid.reach
        else:
            rows = layers
        if self._starts.size < grid.dims[2] + 1:
            self._starts = np.zeros(grid.dims[2] + 1, dtype=np.int64)
        if self._runs.size != 2 * workers + 1:
            self._runs = np.zeros(2 * workers + 1, dtype=np.int64)
        if axis in (SLABS_Y, SLABS_RUNS) or (axis is None and workers > 1):  # they need the plan's tables
            planned = _slab_plan(grid.cell, n, grid.dims, grid.reach, layers, rows, workers, self._starts,
                                 self._runs)
            axis = planned if axis is None else axis
        elif axis is None:
            axis = SLABS_Z
        return (rows if axis == SLABS_Y else layers), workers, axis

    def density(self, pos, mass, n, grid, walls, h, kind, out, layers: int | None = None,
                axis: int | None = None) -> None:
        """Summation density into out[:n] and the lists, widening them (rarely) when a particle has more
        neighbours than fit. ``layers``: cell layers (or rows) per thread's slab (default: one slab for
        one thread; for more, z slabs of ``reach`` layers or y slabs of 2 ``reach`` rows: thinner y
        slabs took 8 % longer on the fountain, 3 % on the peer dam break); ``axis``: SLABS_Z or
        SLABS_Y (default: one slab in z for one thread, else ``_slab_plan``'s choice)."""
        self.reserve(n)
        thickness, workers, axis = self.slab_layout(grid, n, layers, axis)
        while True:
            _density_and_lists(pos, mass, n, grid.cell, grid.span, grid.dims, grid.lo, grid.cell_size,
                               grid.reach, h, kind, walls.position, walls.psi, walls.first, walls.spans,
                               walls.rows, thickness, workers, axis,
                               self._runs if axis == SLABS_RUNS else self._starts, self.nbr, self.count,
                               self.wall_nbr, self.wall_count, out)
            self.fullest = int(self.count[:n].max()) if n else 0
            self.fullest_wall = int(self.wall_count[:n].max()) if n else 0
            if self.fullest <= self.width and self.fullest_wall <= self.wall_width:
                return
            self.width = max(self.width, int(self.fullest * 1.25) + 1)
            self.wall_width = max(self.wall_width, int(self.fullest_wall * 1.25) + 1)
            self._alloc()
