"""Uniform-grid neighbour search against brute force, on the awkward cases too."""
import numpy as np
import pytest

from fountain_sim.sph.boundary import BoundaryParticles
from fountain_sim.sph.density import SLABS_RUNS, SLABS_Y, SLABS_Z, NeighbourLists, _slab_plan
from fountain_sim.sph.grid import INSERTION_SORT_MAX, UniformGrid


def brute_force(points, radius):
    d = points[:, None, :] - points[None, :, :]
    close = (d ** 2).sum(-1) < radius * radius
    np.fill_diagonal(close, False)
    return [set(np.nonzero(row)[0]) for row in close]


def grid_neighbours(points, lo, hi, radius, reach=1, layers=None, axis=None):
    """Neighbours as the engine finds them: grid sort, then the density pass that fills the lists
    (``layers``: the threads' slab thickness in cells, ``axis`` their direction; None: the engine's
    choice)."""
    n = len(points)
    grid = UniformGrid(lo, hi, radius / reach, n, reach)
    order = grid.sort(points, n).copy()
    sorted_pts = np.ascontiguousarray(points[order])
    no_walls = BoundaryParticles(np.zeros((0, 3)), lo, hi, radius, 1.0, 1000.0, reach)
    lists = NeighbourLists(n, 2.0)
    lists.width = 4  # start narrow: the lists must widen themselves for the dense sets below
    lists.wall_width = 4
    lists.capacity = 0
    lists.reserve(n)
    lists.density(sorted_pts, np.ones(n), n, grid, no_walls, radius, 0, np.zeros(n), layers, axis)
    result = [set() for _ in points]
    for k in range(n):
        result[order[k]] = set(order[lists.nbr[k, :lists.count[k]]])
    return result, grid, order


@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("slabs", ["one", "thinnest"])
@pytest.mark.parametrize("axis", [SLABS_Z, SLABS_Y, SLABS_RUNS])
def test_random_points_match_brute_force(reach, slabs, axis):
    """Both slab layouts of the pair pass (one thread: one slab; more: slabs of ``reach`` layers),
    in z and in y."""
    rng = np.random.default_rng(0)
    pts = rng.uniform(0.0, 1.0, (1500, 3))
    layers = 10 ** 6 if slabs == "one" else reach
    assert grid_neighbours(pts, [0, 0, 0], [1, 1, 1], 0.07, reach, layers, axis)[0] == brute_force(pts, 0.07)


@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("layers", [None, 1])
@pytest.mark.parametrize("axis", [None, SLABS_Y, SLABS_RUNS])
def test_points_on_cell_faces_domain_edges_and_outside(reach, layers, axis):
    """Exact cell-face coordinates, the domain faces, and points far outside the grid are all found."""
    rng = np.random.default_rng(1)
    r = 0.1
    faces = rng.integers(0, 11, (400, 3)) * r                    # on cell faces and domain faces
    jittered = faces + rng.choice([-1e-12, 0.0, 1e-12], faces.shape)
    outside = rng.uniform(-0.5, 1.5, (400, 3))                   # many outside [0, 1]^3
    pts = np.concatenate([faces, jittered, outside, rng.uniform(0, 1, (300, 3))])
    assert grid_neighbours(pts, [0, 0, 0], [1, 1, 1], r, reach, layers and reach, axis)[0] == brute_force(pts, r)


def test_the_sort_is_by_cell_then_by_x_stable_and_cells_are_contiguous():
    rng = np.random.default_rng(2)
    pts = rng.uniform(0.0, 1.0, (2000, 3))
    pts[::7, 0] = np.round(pts[::7, 0], 1) + 0.05  # equal x within many cells: ties keep the input order
    _, grid, order = grid_neighbours(pts, [0, 0, 0], [1, 1, 1], 0.1)
    cells = grid.cell[: len(pts)]
    assert np.all(np.diff(cells) >= 0)
    ties = 0
    for c in np.unique(cells):
        members = order[cells == c]
        x = pts[members, 0]
        assert np.all(np.diff(x) >= 0), "a cell's particles are in ascending x"
        tied = np.diff(x) == 0
        ties += int(tied.sum())
        assert np.all(np.diff(members)[tied] > 0), "particles of equal x keep their input order"
        begin, end = grid.span[c]
        assert end - begin == members.size and np.all(cells[begin:end] == c)
    assert ties > 0
    row = cells // grid.dims[0]
    for r in np.unique(row)[:50]:  # and so a row's span of cells is in ascending x
        assert np.all(np.diff(pts[order[row == r], 0]) >= 0)


def test_a_crowded_cell_is_ordered_by_x_too():
    """More points in a cell than an insertion sort should take (grid.INSERTION_SORT_MAX): a clump,
    in descending x with ties, comes out in ascending x with the ties in input order."""
    n = 20 * INSERTION_SORT_MAX
    x = np.repeat(np.linspace(0.59, 0.51, n // 4), 4)  # descending, four points per x
    pts = np.column_stack([x, np.full(n, 0.55), np.full(n, 0.55)])
    grid = UniformGrid([0, 0, 0], [1, 1, 1], 0.1, n)
    order = grid.sort(pts, n)
    assert np.unique(grid.cell[:n]).size == 1
    assert np.all(np.diff(pts[order, 0]) >= 0)
    tied = np.diff(pts[order, 0]) == 0
    assert tied.sum() == n - n // 4 and np.all(np.diff(order)[tied] > 0)


def test_degenerate_grid_one_cell():
    pts = np.random.default_rng(3).uniform(0, 0.05, (50, 3))
    assert grid_neighbours(pts, [0, 0, 0], [0.05, 0.05, 0.05], 0.5)[0] == brute_force(pts, 0.5)


@pytest.mark.parametrize("reach", [1, 2])
@pytest.mark.parametrize("layers", [None, 1, 2])
@pytest.mark.parametrize("axis", [SLABS_Z, SLABS_Y, SLABS_RUNS])
def test_density_and_wall_lists_match_brute_force(reach, layers, axis):
    """Density (each fluid pair visited once, added to both) and the wall lists, against direct sums,
    with particles and walls inside and outside the grid."""
    from fountain_sim.sph.kernels import kernel_values

    rng = np.random.default_rng(4)
    lo, hi, h = np.zeros(3), np.ones(3), 0.09
    pts = np.concatenate([rng.uniform(-0.2, 1.2, (700, 3)), rng.uniform(0.4, 0.6, (500, 3))])
    floor = np.c_[rng.uniform(0.0, 1.0, (300, 2)), np.zeros(300)]
    walls = np.concatenate([rng.uniform(-0.2, 1.2, (600, 3)), floor])
    n = len(pts)
    grid = UniformGrid(lo, hi, h / reach, n, reach)
    order = grid.sort(pts, n).copy()
    p = np.ascontiguousarray(pts[order])
    mass = rng.uniform(0.5, 1.5, n)
    b = BoundaryParticles(walls, lo, hi, h, 1.0, 1000.0, reach)
    b.psi[:] = rng.uniform(0.5, 1.5, b.n)
    lists = NeighbourLists(n, 2.0)
    rho = np.zeros(n)
    lists.density(p, mass, n, grid, b, h, 0, rho, layers and layers * reach, axis)

    rf = np.sqrt(((p[:, None] - p[None]) ** 2).sum(-1))
    rw = np.sqrt(((p[:, None] - b.position[None]) ** 2).sum(-1))
    wf = kernel_values(rf.ravel(), h, 0).reshape(rf.shape)
    ww = kernel_values(rw.ravel(), h, 0).reshape(rw.shape)
    np.testing.assert_allclose(rho, wf @ mass + ww @ b.psi, rtol=1e-12)
    for i in range(n):
        assert list(lists.wall_nbr[i, :lists.wall_count[i]]) == list(np.nonzero(rw[i] < h)[0]), "ascending"
        assert sorted(lists.nbr[i, :lists.count[i]]) == sorted(set(np.nonzero(rf[i] < h)[0]) - {i})


@pytest.mark.parametrize("reach", [1, 2])
def test_wall_lists_on_half_cell_faces_and_outside_the_grid(reach):
    """The walls' half-cell tables (``boundary.half_cell_tables``) miss no wall neighbour of a particle on
    a half cell's face, a hair off it, or outside the grid (binned into a border cell, whose outer halves
    reach to infinity), with walls there too."""
    rng = np.random.default_rng(5)
    lo, hi, h = np.zeros(3), np.ones(3), 0.1
    half = 0.5 * h / reach
    faces = rng.integers(-2, int(round(1.0 / half)) + 3, (600, 3)) * half
    pts = faces + rng.choice([-1e-12, 0.0, 1e-12], faces.shape)
    walls = np.concatenate([rng.integers(-2, int(round(1.0 / half)) + 3, (600, 3)) * half,
                            rng.uniform(-0.3, 1.3, (600, 3))])
    n = len(pts)
    grid = UniformGrid(lo, hi, h / reach, n, reach)
    p = np.ascontiguousarray(pts[grid.sort(pts, n)])
    b = BoundaryParticles(walls, lo, hi, h, 1.0, 1000.0, reach)
    lists = NeighbourLists(n, 2.0)
    lists.density(p, np.ones(n), n, grid, b, h, 0, np.zeros(n))
    rw = np.sqrt(((p[:, None] - b.position[None]) ** 2).sum(-1))
    found = [list(lists.wall_nbr[i, :lists.wall_count[i]]) for i in range(n)]
    assert found == [list(np.nonzero(rw[i] < h)[0]) for i in range(n)]
    assert sum(map(len, found)) > n


def test_the_threads_slab_flat_water_in_y_and_cut_deep_water_into_even_runs():
    """The pair pass deals the particles across the layout that shares them out better: a basin's water
    lies in two cell layers (z slabs would give one thread all of it, and it is too shallow for runs: a
    run between two others must span more than a layer and a row of cells); deep water, denser at the
    bottom as a dam break's is (its layers' shares differ, so z slabs cannot split it evenly), is cut
    into four runs of about a quarter each, at cell boundaries, each inner run thick enough."""
    rng = np.random.default_rng(5)
    lo, hi, h = np.zeros(3), np.ones(3), 0.05
    flat = np.c_[rng.uniform(0.0, 1.0, (3000, 2)), rng.uniform(0.0, 0.09, 3000)]
    deep = np.c_[rng.uniform(0.0, 1.0, (6000, 2)), 0.5 * rng.uniform(0.0, 1.0, 6000) ** 2]
    for pts, expected in ((flat, SLABS_Y), (deep, SLABS_RUNS)):
        n = len(pts)
        grid = UniformGrid(lo, hi, h, n, 1)
        grid.sort(pts, n)
        starts = np.zeros(grid.dims[2] + 1, dtype=np.int64)
        runs = np.zeros(5, dtype=np.int64)
        assert _slab_plan(grid.cell, n, grid.dims, 1, 1, 2, 2, starts, runs) == expected
        layer = grid.cell[:n] // (grid.dims[0] * grid.dims[1])
        assert np.array_equal(starts, np.searchsorted(layer, np.arange(grid.dims[2] + 1)))
        cell = grid.cell[:n]
        if expected == SLABS_Y:
            assert list(runs) == [0, n, n, n, n], "too shallow: one run, so a pass told to take runs is still right"
            continue
        assert runs[0] == 0 and runs[-1] == n and np.all(np.abs(np.diff(runs) - n / 4) < 0.01 * n)
        assert all(cell[b] != cell[b - 1] for b in runs[1:-1]), "cut between cells"
        reach_cells = grid.dims[0] * grid.dims[1] + grid.dims[0] + 1
        assert all(cell[runs[c + 1]] - cell[runs[c] - 1] > reach_cells for c in (1, 2))


def test_sparse_domain_and_repeated_sorts_leave_no_stale_cells():
    """A domain of 8 million cells holding a few hundred points (the sort touches only occupied cells
    and their row windows), sorted again after the points moved, with fewer points and then more (the
    table grows): each time every row span equals the sorted range of its cells, the rest of the table
    reads empty, and every neighbour set is exact."""
    from fountain_sim.sph.grid import EMPTY, row_span

    rng = np.random.default_rng(5)
    lo, hi, r = np.zeros(3), np.full(3, 20.0), 0.1
    grid = UniformGrid(lo, hi, r, 100, 1)
    assert grid.cell_count == 200 ** 3
    lists = NeighbourLists(100, 2.0)
    no_walls = BoundaryParticles(np.zeros((0, 3)), lo, hi, r, 1.0, 1000.0)
    d = grid.dims
    for n, centre in [(300, 3.0), (120, 11.0), (900, 3.05)]:
        pts = centre + rng.normal(0.0, 0.15, (n, 3))
        order = grid.sort(pts, n).copy()
        p = np.ascontiguousarray(pts[order])
        cells = grid.cell[:n]
        assert np.all(np.diff(cells) >= 0)
        occupied = np.unique(cells)
        assert grid.occupied_count == occupied.size
        windows = (occupied[:, None] + np.arange(-grid.pad, grid.pad + 1)).ravel()
        rest = np.ones(grid.span.shape[0], bool)
        rest[windows] = False
        assert np.all(grid.span[rest, 0] == EMPTY) and np.all(grid.span[rest, 1] == 0)
        for c in windows[::3]:  # every row of three cells around an occupied cell or next to one
            cx, yz = c % d[0], c // d[0]
            if not grid.pad + 1 <= cx <= d[0] - 2 - grid.pad:
                continue
            s, e = row_span(grid.span, d, cx, yz % d[1], yz // d[1], 1)
            first, last = np.searchsorted(cells, [c - 1, c + 2])
            assert (s, e) == (first, last) or (first == last and s >= e)
        lists.reserve(n)
        lists.density(p, np.ones(n), n, grid, no_walls, r, 0, np.zeros(n))
        found = [set() for _ in range(n)]
        for k in range(n):
            found[order[k]] = set(order[lists.nbr[k, :lists.count[k]]])
        assert found == brute_force(pts, r)


def test_row_slots_hold_each_row_of_cells_in_ascending_x_after_every_sort():
    """``UniformGrid.row_slots``: for each (y, z) row of cells, the sorted slots of exactly its
    particles, in ascending x, with points outside the domain binned at its border; built anew after
    each sort (the points move, fewer of them, then more), empty rows (0, 0)."""
    from fountain_sim.sph.grid import first_x_at_or_after

    rng = np.random.default_rng(11)
    lo, hi = np.zeros(3), np.array([1.0, 0.8, 1.2])
    grid = UniformGrid(lo, hi, 0.1, 50, 1)
    d = grid.dims
    for n, spread in [(400, 0.3), (60, 0.1), (1500, 0.5)]:
        pts = rng.normal(0.5, spread, (n, 3))  # some outside the domain on every side
        order = grid.sort(pts, n).copy()
        p = np.ascontiguousarray(pts[order])
        rows = grid.row_slots()
        assert rows.shape == (d[1] * d[2], 2) and rows is grid.row_slots()
        of_row = grid.cell[:n] // d[0]
        for r in range(d[1] * d[2]):
            s, e = rows[r]
            mine = np.flatnonzero(of_row == r)
            if mine.size == 0:
                assert (s, e) == (0, 0)
                continue
            assert (s, e) == (mine[0], mine[-1] + 1) and np.all(np.diff(p[s:e, 0]) >= 0)
            x = p[(s + e) // 2, 0]
            assert first_x_at_or_after(p, s, e, x) == s + np.searchsorted(p[s:e, 0], x)
            assert first_x_at_or_after(p, s, e, np.inf) == e and first_x_at_or_after(p, s, e, -np.inf) == s
