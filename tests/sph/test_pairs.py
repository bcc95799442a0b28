"""The per-pair gradient cache (``pairs.py``) against the kernel evaluated directly, and DFSPH's
closed-form wall sum against the per-pair wall loop it replaces."""
from __future__ import annotations

import numpy as np
import pytest

from fountain_sim.bench.peers import with_solver
from fountain_sim.sph import Scene, Simulation
from fountain_sim.sph.kernels import kernel_gradients
from fountain_sim.sph.solvers.dfsph import dfsph_correct


@pytest.fixture(scope="module")
def tank():
    """The DFSPH tank after a few steps: fluid and wall neighbours, a cache filled by the solver."""
    scene = with_solver(Scene.load("hydrostatic_tank"), "dfsph", {"fluid.spacing": 0.05})
    sim = Simulation(scene)
    for _ in range(3):
        sim.step()
    sim.update_neighbours()
    sim.compute_density()
    sim.solver.pairs.update(sim)
    return sim


def test_cache_holds_volume_times_kernel_gradient_per_stored_pair(tank):
    sim, c, nl = tank, tank.solver.pairs, tank.neighbours
    a, b, n = sim.pool.arrays, sim.walls, sim.pool.n
    rho0, g = sim.values["fluid.rest_density"], np.asarray(sim.values["gravity"])
    assert c.fluid.dtype == np.float32 and nl.wall_count[:n].sum() > 0
    for i in range(0, n, max(1, n // 40)):
        j = nl.nbr[i, :nl.count[i]]
        want = (a["mass"][j] / rho0)[:, None] * kernel_gradients(a["position"][i] - a["position"][j], sim.support,
                                                                    sim.kernel)
        np.testing.assert_array_equal(c.index[i, :nl.count[i]], j)
        got = c.fluid[i, :, :nl.count[i]].T
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6 * np.abs(want).max())
        np.testing.assert_allclose(c.fluid_sum[i], want.sum(axis=0), rtol=1e-6, atol=1e-4)
        bj = nl.wall_nbr[i, :nl.wall_count[i]]
        d = a["position"][i] - b.position[bj]
        wall = (b.psi[bj] / rho0)[:, None] * kernel_gradients(d, sim.support, sim.kernel)
        np.testing.assert_allclose(c.wall[i, :, :nl.wall_count[i]].T, wall, rtol=1e-6, atol=1e-4)
        np.testing.assert_allclose(c.wall_up[i, :nl.wall_count[i]], -(d @ g), rtol=1e-6, atol=1e-6)
        if len(bj):
            assert c.wall_up_min[i] == pytest.approx((-(d @ g)).min(), rel=1e-6)


@pytest.mark.parametrize("lift", [0.0, 1e-5, 1e-3])
def test_dfsph_closed_form_wall_sum_equals_the_wall_loop(tank, lift):
    """Where no wall value is cut at 0 the wall sum is linear in k: the shortcut must give what the
    per-pair loop gives; a lift of 1e-3 s^2 cuts many wall values, so both paths run."""
    sim, c, nl, n = tank, tank.solver.pairs, tank.neighbours, tank.pool.n
    rng = np.random.default_rng(1)
    ksum = rng.uniform(0.0, 2e-5, n) * (rng.random(n) < 0.8)
    k = rng.uniform(-1e-5, 1e-5, n)
    k = np.maximum(ksum + k, 0.0) - ksum
    results = []
    for low in (c.wall_up_min[:n], np.full(n, -np.inf)):  # the shortcut where it applies; the loop everywhere
        vel = np.zeros((n, 3))
        ks = ksum.copy()
        dfsph_correct(n, c.index, nl.count, nl.wall_count, c.fluid, c.wall, c.wall_up, c.wall_sum, c.wall_up_sum,
                      np.ascontiguousarray(low), ks, k, 1.0, lift, vel)
        np.testing.assert_allclose(ks, ksum + k)
        results.append(vel)
    assert np.abs(results[1]).max() > 0
    np.testing.assert_allclose(results[0], results[1], rtol=1e-5, atol=1e-6 * np.abs(results[1]).max())


def test_the_solve_residual_is_the_same_sum_at_any_thread_count():
    """dfsph_errors sums its residual in fixed blocks, then in block order: the same bits on 1 and 2
    threads (and on TBB, whose scheduling orders a plain prange reduction differently run to run), so
    identical runs stop their solves after identical iteration counts. (A plain prange sum gave
    146.09381205404918 on 1 thread and ...4920 on 2 here.)"""
    import numba

    from fountain_sim.bench.peers import case_scene
    from fountain_sim.sph.solvers.dfsph import RESIDUAL_BLOCKS, dfsph_errors

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.fail("this test needs numba to have at least 2 threads (NUMBA_NUM_THREADS)")
    sim = Simulation(case_scene("dfsph", 16))  # 4,096 particles: enough for the threads to split the sum
    for _ in range(3):
        sim.step()
    sim.update_neighbours()
    sim.compute_density()
    sim.solver.pairs.update(sim)
    c, nl = sim.solver.pairs, sim.neighbours
    a, n = sim.pool.arrays, sim.pool.n
    rng = np.random.default_rng(7)
    vel = rng.standard_normal((n, 3))
    ksum = np.where(rng.random(n) < 0.5, rng.random(n), 0.0)
    factor = rng.random(n)
    totals = []
    before = numba.get_num_threads()
    try:
        for threads in (1, 2, 2, 1, 2):
            numba.set_num_threads(threads)
            k_out = np.zeros(n)
            totals.append(dfsph_errors(vel, a["density"], n, nl.nbr, nl.count, nl.wall_count, c.fluid, c.wall_sum,
                                       1000.0, 1e-3, False, factor, ksum, 1.0, k_out, np.empty(RESIDUAL_BLOCKS)))
    finally:
        numba.set_num_threads(before)
    assert totals[0] > 0.0 and len(set(totals)) == 1, totals
