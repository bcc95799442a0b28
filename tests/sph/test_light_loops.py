"""The light per-particle kernels take a serial branch below ``kernels.LIGHT_PARALLEL_MIN`` particles and a
parallel loop above it: both branches must give the same rows, counts and maxima. Each kernel runs once on
N rows (parallel) and once on chunks of fewer than LIGHT_PARALLEL_MIN rows (serial); the rows are
independent, so the results must agree bit for bit."""
import numpy as np
import pytest

from fountain_sim.sph import boundary, effects, grid, simulation, state
from fountain_sim.sph.kernels import LIGHT_PARALLEL_MIN
from fountain_sim.sph.solvers import dfsph, wcsph

N = LIGHT_PARALLEL_MIN + 1234
CHUNK = LIGHT_PARALLEL_MIN // 3


def chunks():
    return [(a, min(a + CHUNK, N)) for a in range(0, N, CHUNK)]


def fields(seed=0):
    rng = np.random.default_rng(seed)
    return {"pos": rng.uniform(-1.0, 1.0, (N, 3)), "vel": rng.normal(0.0, 3.0, (N, 3)),
            "acc": rng.normal(0.0, 9.0, (N, 3)), "age": rng.uniform(0.0, 1.0, N),
            "density": rng.uniform(900.0, 1100.0, N), "pressure": rng.normal(0.0, 100.0, N),
            "sums": rng.normal(0.0, 1.0, (N, 3)), "sq": rng.uniform(0.0, 1.0, N),
            "count": rng.integers(0, 3, N).astype(np.int32), "walls": rng.integers(0, 2, N).astype(np.int32)}


def both(run):
    """(result of run(full arrays, 0, N), the chunked results) for a kernel wrapper run(f, a, b) that
    returns the arrays it wrote and its return value."""
    whole = run(fields(), 0, N)
    f = fields()
    parts = [run(f, a, b) for a, b in chunks()]
    return whole, parts


ROW_KERNELS = {
    "symplectic_euler": lambda f, a, b: (simulation._symplectic_euler(f["pos"][a:b], f["vel"][a:b], f["acc"][a:b],
                                                                       f["age"][a:b], b - a, 1e-3), f["pos"], f["vel"], f["age"]),
    "fill3": lambda f, a, b: (simulation._fill3(f["acc"][a:b], b - a, 1.0, 2.0, 3.0), f["acc"]),
    "dfsph_factors": lambda f, a, b: (dfsph.dfsph_factors(b - a, f["sums"][a:b], f["sq"][a:b], f["acc"][a:b],
                                                          f["age"][a:b]), f["age"]),
    "predict": lambda f, a, b: (dfsph._predict(f["vel"][a:b], f["acc"][a:b], b - a, 1e-3, f["pos"][a:b]), f["pos"]),
    "finish": lambda f, a, b: (dfsph._finish(f["vel"][a:b], f["pos"][a:b], b - a, 1e-3, f["acc"][a:b], f["sq"][a:b],
                                             f["density"][a:b], 1000.0, f["age"][a:b], f["pressure"][a:b]),
                               f["acc"], f["age"], f["pressure"]),
    "warm": lambda f, a, b: (dfsph._warm(f["sq"][a:b], b - a, 0.6, f["age"][a:b]), f["age"]),
    "clamp_to_domain": lambda f, a, b: (boundary.clamp_to_domain(f["pos"][a:b], f["vel"][a:b], b - a,
                                                                 np.full(3, -0.5), np.full(3, 0.5)), f["pos"], f["vel"]),
    "floor": lambda f, a, b: (effects._floor(f["pos"][a:b], f["vel"][a:b], b - a, -0.2, 0.3, 0.5), f["pos"], f["vel"]),
    "equation_of_state": lambda f, a, b: (wcsph.equation_of_state(f["density"][a:b], b - a, 1000.0, 5e4, True, True,
                                                                  f["pressure"][a:b], f["age"][a:b]),
                                          f["pressure"], f["age"]),
    "assign_cells": lambda f, a, b: (None, _cells(f["pos"][a:b], b - a)),
}


def _cells(pos, n):
    out = np.zeros(n, dtype=np.int64)
    grid._assign_cells(pos, n, np.full(3, -1.0), 10.0, np.array([24, 20, 20]), 2, out)
    return out


@pytest.mark.parametrize("name", sorted(ROW_KERNELS))
def test_a_light_kernel_gives_the_same_rows_serial_and_parallel(name):
    whole, parts = both(ROW_KERNELS[name])
    if name == "assign_cells":
        np.testing.assert_array_equal(whole[1], np.concatenate([p[1] for p in parts]))
        return
    for k, array in enumerate(whole[1:], start=1):
        np.testing.assert_array_equal(array, parts[-1][k], err_msg=f"{name}: output {k}")
    if whole[0] is not None:  # a count: the chunks' counts add up to it
        assert whole[0] == sum(p[0] for p in parts)
    if name == "clamp_to_domain":
        assert whole[0] > 0  # the case exercises the corrections


def test_the_norms_are_the_same_maxima_serial_and_parallel():
    f = fields()
    whole = simulation._max_norms(f["vel"], f["acc"], N, f["count"], f["walls"], True)
    parts = [simulation._max_norms(f["vel"][a:b], f["acc"][a:b], b - a, f["count"][a:b], f["walls"][a:b], True)
             for a, b in chunks()]
    assert whole == tuple(max(p[k] for p in parts) for k in range(3))
    assert whole[1] > 0.0  # some rows have no neighbour


def test_a_reorder_gathers_the_same_rows_serial_and_parallel():
    rng = np.random.default_rng(3)
    order = rng.permutation(N).astype(np.int64)
    src = (rng.normal(size=(N, 3)), rng.normal(size=N), rng.integers(0, 1000, N).astype(np.int64),
           rng.integers(0, 100, N).astype(np.int8))
    for pieces in ([(0, N)], chunks()):  # one parallel call, or serial ones over chunks of the order
        groups = [np.zeros_like(a) for a in src]
        plain = [np.zeros_like(a) for a in src[:2]]
        for a, b in pieces:
            state._gather_groups(order[a:b], b - a, (src[0],), (groups[0][a:b],), (src[1],), (groups[1][a:b],),
                                 (src[2],), (groups[2][a:b],), (src[3],), (groups[3][a:b],))
            state._gather_2d(src[0], order[a:b], b - a, plain[0][a:b])
            state._gather_1d(src[1], order[a:b], b - a, plain[1][a:b])
        for a, got in zip(src + src[:2], groups + plain):
            np.testing.assert_array_equal(got, a[order])


@pytest.mark.parametrize("n", [LIGHT_PARALLEL_MIN // 4, N])
def test_the_grid_orders_cells_by_x_serial_and_parallel(n):
    """Below the threshold the cells are ordered serially, above it in parallel: by cell, then by x."""
    rng = np.random.default_rng(5)
    pos = rng.uniform(0.0, 1.0, (n, 3))
    g = grid.UniformGrid([0.0, 0.0, 0.0], [1.0, 1.0, 1.0], 0.1, n)
    order = g.sort(pos, n).copy()
    cells = np.zeros(n, dtype=np.int64)
    grid._assign_cells(pos, n, g.lo, g.inv_cell, g.dims, g.pad, cells)
    np.testing.assert_array_equal(order, np.lexsort((pos[:, 0], cells)))
