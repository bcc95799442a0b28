"""The per-pair gradient cache (``pairs.py``) against the kernel evaluated directly, and DFSPH's
closed-form wall sum against the per-pair wall loop it replaces."""
from __future__ import annotations

import numpy as np
import pytest

from fountain_sim.sph import Scene, Simulation
from fountain_sim.sph.kernels import CUBIC, WENDLAND, kernel_grad_factor, kernel_gradients
from fountain_sim.sph.pairs import FIXED_MAX, PairCache, gradient_bound
from fountain_sim.sph.solvers.dfsph import dfsph_correct


@pytest.fixture(scope="module")
def tank():
    """The DFSPH tank after a few steps: fluid and wall neighbours, a cache filled by the solver."""
    scene = Scene.load("hydrostatic_tank").with_solver("dfsph", {"fluid.spacing": 0.05})
    sim = Simulation(scene)
    for _ in range(3):
        sim.step()
    sim.update_neighbours()
    sim.compute_density()
    sim.solver.pairs.update(sim)
    return sim


def test_cache_holds_volume_times_kernel_gradient_per_stored_pair(tank):
    """The fluid rows in fixed point: each entry within half a unit of V_j grad W_ij, the unit no
    coarser than the largest entry / FIXED_MAX; the neighbour as its offset in the sorted order."""
    sim, c, nl = tank, tank.solver.pairs, tank.neighbours
    a, b, n = sim.pool.arrays, sim.walls, sim.pool.n
    rho0, g = sim.values["fluid.rest_density"], np.asarray(sim.values["gravity"])
    assert c.fluid.dtype == np.int16 and c.index.dtype == np.int16 and nl.wall_count[:n].sum() > 0
    for i in range(0, n, max(1, n // 40)):
        j = nl.nbr[i, :nl.count[i]]
        want = (a["mass"][j] / rho0)[:, None] * kernel_gradients(a["position"][i] - a["position"][j], sim.support,
                                                                    sim.kernel)
        np.testing.assert_array_equal(i + c.index[i, :nl.count[i]], j)
        got = c.gradients(i, nl.count[i])
        assert np.abs(got - want).max() <= 0.5 * c.unit * (1 + 1e-9)
        np.testing.assert_allclose(c.fluid_sum[i], want.sum(axis=0), rtol=1e-6, atol=1e-4)
        bj = nl.wall_nbr[i, :nl.wall_count[i]]
        d = a["position"][i] - b.position[bj]
        wall = (b.psi[bj] / rho0)[:, None] * kernel_gradients(d, sim.support, sim.kernel)
        np.testing.assert_allclose(c.wall[i, :, :nl.wall_count[i]].T, wall, rtol=1e-6, atol=1e-4)
        np.testing.assert_allclose(c.wall_up[i, :nl.wall_count[i]], -(d @ g), rtol=1e-6, atol=1e-6)
        if len(bj):
            assert c.wall_up_min[i] == pytest.approx((-(d @ g)).min(), rel=1e-6)
    volume = a["mass"][:n].max() / rho0
    assert c.unit * FIXED_MAX == pytest.approx(volume * gradient_bound(sim.support, sim.kernel), rel=1e-12)


@pytest.mark.parametrize("entries, dtype, rtol", [("float32", np.float32, 1e-6), ("float64", np.float64, 1e-12)])
def test_float_rows_hold_the_gradients_themselves(tank, entries, dtype, rtol):
    """``dfsph.pair_rows`` float32 / float64: unit 1, each entry V_j grad W_ij to that type's precision (the
    wall rows float64 too with float64), and the 16-bit rows within half a unit of them."""
    sim, nl, n = tank, tank.neighbours, tank.pool.n
    fixed = tank.solver.pairs
    exact = PairCache()
    exact.update(sim, entries)
    assert exact.unit == 1.0 and exact.fluid.dtype == dtype
    assert exact.wall.dtype == (np.float64 if entries == "float64" else np.float32)
    a, rho0 = sim.pool.arrays, sim.values["fluid.rest_density"]
    for i in range(0, n, max(1, n // 40)):
        j = nl.nbr[i, :nl.count[i]]
        want = (a["mass"][j] / rho0)[:, None] * kernel_gradients(a["position"][i] - a["position"][j], sim.support,
                                                                    sim.kernel)
        got = exact.gradients(i, nl.count[i])
        np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * np.abs(want).max())
        assert np.abs(fixed.gradients(i, nl.count[i]) - got).max() <= 0.5 * fixed.unit * (1 + 1e-6)


def test_pair_rows_change_between_steps():
    """A live ``sim.set`` of ``dfsph.pair_rows`` takes effect at the next step (new rows of the new type)."""
    sim = Simulation(Scene.load("hydrostatic_tank").with_solver("dfsph", {"fluid.spacing": 0.06}))
    sim.step()
    assert sim.solver.pairs.fluid.dtype == np.int16
    for entries, dtype in (("float64", np.float64), ("float32", np.float32), ("fixed16", np.int16)):
        sim.set("dfsph.pair_rows", entries)
        sim.step()
        assert sim.solver.pairs.fluid.dtype == dtype and sim.solver.pairs.entries == entries
    assert np.isfinite(sim.pool.arrays["position"][:sim.pool.n]).all()


@pytest.mark.parametrize("kind, q_peak", [(CUBIC, 1.0 / 3.0), (WENDLAND, 0.25)])
def test_gradient_bound_is_the_kernels_steepest_slope_raised_a_little(kind, q_peak):
    """No pair's entry can exceed the fixed-point range: the bound is at least the kernel's steepest
    |dW/dr| (cubic spline at q = 1/3, Wendland C2 at q = 1/4) and at most 2 % above it."""
    h = 0.06
    r = q_peak * h
    steepest = abs(kernel_grad_factor(r, h, kind)) * r
    assert steepest <= gradient_bound(h, kind) <= 1.02 * steepest


def test_pair_entries_of_equal_volumes_are_exact_opposites(tank):
    """Rounding is odd, so i's entry for j and j's for i cancel to the bit: the sweeps' forces stay
    pairwise equal and opposite (momentum)."""
    c, nl, n = tank.solver.pairs, tank.neighbours, tank.pool.n
    checked = 0
    for i in range(0, n, max(1, n // 40)):
        for k in range(nl.count[i]):
            j = i + int(c.index[i, k])
            back = np.flatnonzero(j + c.index[j, :nl.count[j]] == i)
            assert back.size == 1
            np.testing.assert_array_equal(c.fluid[j, :, back[0]], -c.fluid[i, :, k])
            checked += 1
    assert checked > 100


def test_pairs_too_far_apart_for_the_narrow_index_get_a_wide_one():
    """A step whose farthest pair lies more than NARROW_REACH apart in the sorted order is filled
    again with an int32 index (an int16 one would wrap); the next step that fits narrows it back."""
    from fountain_sim.sph import pairs

    scene = Scene.load("hydrostatic_tank").with_solver("dfsph", {"fluid.spacing": 0.05})
    sim = Simulation(scene)
    sim.step()
    sim.update_neighbours()
    sim.compute_density()
    c, nl, n = sim.solver.pairs, sim.neighbours, sim.pool.n
    reach = c.farthest
    assert 0 < reach <= pairs.NARROW_REACH and c.index.dtype == np.int16
    before = pairs.NARROW_REACH
    try:
        pairs.NARROW_REACH = reach - 1
        c.update(sim)
        assert c.index.dtype == np.int32
        for i in range(n):
            np.testing.assert_array_equal(i + c.index[i, :nl.count[i]], nl.nbr[i, :nl.count[i]])
    finally:
        pairs.NARROW_REACH = before
    c.update(sim)
    assert c.index.dtype == np.int16
    for i in range(n):
        np.testing.assert_array_equal(i + c.index[i, :nl.count[i]], nl.nbr[i, :nl.count[i]])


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
        dfsph_correct(n, c.index, nl.count, nl.wall_count, c.fluid, c.unit, c.wall, c.wall_up, c.wall_sum,
                      c.wall_up_sum, np.ascontiguousarray(low), ks, k, 1.0, lift, vel)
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
            totals.append(dfsph_errors(vel, a["density"], n, c.index, nl.count, nl.wall_count, c.fluid, c.unit,
                                       c.wall_sum, 1000.0, 1e-3, False, factor, ksum, 1.0, k_out,
                                       np.empty(RESIDUAL_BLOCKS)))
    finally:
        numba.set_num_threads(before)
    assert totals[0] > 0.0 and len(set(totals)) == 1, totals
