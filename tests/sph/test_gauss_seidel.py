"""DFSPH's Gauss-Seidel sweep (``dfsph.sweep: gauss_seidel``): its slab plan, its thread independence,
and that each update is the projection it claims to be."""
from __future__ import annotations

import numba
import numpy as np
import pytest

from fountain_sim.bench.peers import case_scene
from fountain_sim.sph import Simulation
from fountain_sim.sph.solvers.dfsph import (RESIDUAL_BLOCKS, _gauss_seidel, _jacobi, dfsph_errors, dfsph_factors,
                                            dfsph_sweep, sweep_bands, sweep_plan)


def _prepared(seconds: float = 0.25, n_side: int = 16):
    """The peer dam break (4,096 particles) after ``seconds``, its pair cache and factors filled."""
    sim = Simulation(case_scene("dfsph", n_side))
    sim.advance(seconds)
    sim.update_neighbours()
    sim.compute_density()
    solver = sim.solver
    solver._buffers()
    solver.pairs.update(sim)
    c, n = solver.pairs, sim.pool.n
    dfsph_factors(n, c.fluid_sum, c.fluid_sq, c.wall_sum, solver.factor)
    return sim


def _slab_of(sim, plan) -> np.ndarray:
    starts, ends, first, slabs = plan
    slab = np.full(sim.pool.n, -1)
    for s in range(slabs):
        for r in range(first[s], first[s + 1]):
            assert (slab[starts[r]:ends[r]] == -1).all(), "a particle in two runs"
            slab[starts[r]:ends[r]] = s
    return slab


@pytest.mark.parametrize("seconds", [0.0, 0.6])
def test_the_sweep_plan_covers_every_particle_once_and_slabs_of_a_phase_share_no_neighbourhood(seconds):
    """Every particle is in exactly one slab, and no particle is in or next to two slabs of one phase:
    what lets threads sweep them at once. At 0 s the block stands 8 layers tall, and the plan cuts it
    into six runs of equal counts (``grid.balanced_runs``); at 0.6 s it has spread, into slabs of rows."""
    sim = _prepared(seconds)
    n = sim.pool.n
    plan = sweep_plan(sim.grid.cell, n, sim.grid.dims, sim.grid.reach, *sim.grid.occupied_cells())
    slab = _slab_of(sim, plan)
    assert (slab >= 0).all()
    nl = sim.neighbours
    rows = np.repeat(np.arange(n), nl.count[:n])
    cols = np.concatenate([nl.nbr[i, :nl.count[i]] for i in range(n)])
    assert rows.size > 10 * n
    touched = np.zeros((plan[3], n), dtype=bool)  # the particles a slab's sweep reads or writes
    touched[slab, np.arange(n)] = True
    touched[slab[rows], cols] = True
    for phase in range(3):
        assert touched[phase::3].sum(axis=0).max() <= 1
    starts, ends, first, slabs = plan
    if seconds == 0.0:
        assert slabs == 6 and list(first) == list(range(7))
        assert np.all(np.abs((ends - starts) - n / 6) < 0.01 * n)
    else:
        assert slabs >= 6 and len(starts) > slabs  # enough slabs for two threads to share each phase


@pytest.mark.parametrize("workers", [2, 3])
def test_each_thread_sweeps_one_band_of_adjacent_slabs_of_about_its_share(workers):
    """``sweep_bands``: the slabs cut into one band per thread, in order, each holding its share of the
    particles to within one slab's."""
    sim = _prepared(0.6)
    n = sim.pool.n
    starts, ends, first, slabs = sweep_plan(sim.grid.cell, n, sim.grid.dims, sim.grid.reach, *sim.grid.occupied_cells())
    band = sweep_bands(starts, ends, first, slabs, workers)
    assert band[0] == 0 and band[-1] == slabs and np.all(np.diff(band) > 0)
    size = np.array([sum(ends[r] - starts[r] for r in range(first[s], first[s + 1])) for s in range(slabs)])
    held = np.array([size[band[w]:band[w + 1]].sum() for w in range(workers)])
    assert held.sum() == n and np.all(np.abs(held - n / workers) <= size.max())


def _sweep(sim, plan, vel, ksum, divergence: bool, dt: float = 2e-3):
    c, nl, a, n = sim.solver.pairs, sim.neighbours, sim.pool.arrays, sim.pool.n
    scale, lift = (1.0, 0.0) if divergence else (1.0 / dt, dt * dt)
    return dfsph_sweep(*plan, numba.get_num_threads(), c.index, nl.count, nl.wall_count, c.fluid, c.unit, c.wall,
                       c.wall_up, c.wall_sum, c.wall_up_sum, c.wall_up_min, a["density"],
                       sim.values["fluid.rest_density"], dt, divergence, sim.solver.factor, 1.0, a["mass"],
                       1.0 / a["mass"], scale, lift, vel, ksum, np.empty(max(plan[3], 1))) / n


def _residual(sim, vel, ksum, divergence: bool, dt: float = 2e-3) -> float:
    c, nl, a, n = sim.solver.pairs, sim.neighbours, sim.pool.arrays, sim.pool.n
    return dfsph_errors(vel, a["density"], n, c.index, nl.count, nl.wall_count, c.fluid, c.unit, c.wall_sum,
                        sim.values["fluid.rest_density"], dt, divergence, sim.solver.factor, ksum, 1.0, np.zeros(n),
                        np.empty(RESIDUAL_BLOCKS)) / n


def test_a_sweep_gives_the_same_bits_on_one_and_two_threads():
    """Slabs of one phase share no particle's neighbourhood, so the sweep's result does not depend on
    how many threads took them (the plan balances for two threads whatever the count)."""
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.fail("this test needs numba to have at least 2 threads (NUMBA_NUM_THREADS)")
    sim = _prepared(0.4)
    n = sim.pool.n
    plan = sweep_plan(sim.grid.cell, n, sim.grid.dims, sim.grid.reach, *sim.grid.occupied_cells())
    base = sim.pool.arrays["velocity"][:n].copy()
    results = []
    before = numba.get_num_threads()
    try:
        for threads in (1, 2, 1, 2):
            numba.set_num_threads(threads)
            vel, ksum = base.copy(), np.zeros(n)
            residuals = [_sweep(sim, plan, vel, ksum, divergence=False) for _ in range(2)]
            results.append((vel, ksum, residuals))
    finally:
        numba.set_num_threads(before)
    assert np.abs(results[0][0] - base).max() > 0 and results[0][1].max() > 0
    assert 0.0 < results[0][2][1] < results[0][2][0]
    for vel, ksum, residuals in results[1:]:
        assert np.array_equal(vel, results[0][0]) and np.array_equal(ksum, results[0][1])
        assert residuals == results[0][2]  # the residual too: summed per slab, then in slab order


def test_divergence_sweeps_only_take_kinetic_energy_out_and_shrink_the_residual():
    """Each update cancels its particle's own divergence (e_i / D_i, D_i the error operator's diagonal)
    and applies the pair terms to both particles, opposite: a projection in the kinetic-energy metric.
    Sweep after sweep the kinetic energy may only fall, by half of e_i^2 / D_i per update, and the
    residual falls."""
    sim = _prepared(0.3)
    n, a = sim.pool.n, sim.pool.arrays
    plan = sweep_plan(sim.grid.cell, n, sim.grid.dims, sim.grid.reach, *sim.grid.occupied_cells())
    mass = a["mass"][:n]
    vel = a["velocity"][:n].copy()
    ksum = np.zeros(n)

    def kinetic(v):
        return 0.5 * float((mass * (v ** 2).sum(axis=1)).sum())

    energies, residuals = [kinetic(vel)], [_residual(sim, vel, ksum, True)]
    for _ in range(4):
        _sweep(sim, plan, vel, ksum, divergence=True)
        energies.append(kinetic(vel))
        residuals.append(_residual(sim, vel, ksum, True))
    assert all(e1 <= e0 * (1 + 1e-12) for e0, e1 in zip(energies, energies[1:])), energies
    assert energies[-1] < energies[0]
    assert residuals[-1] < 0.5 * residuals[0], residuals


def test_fluid_pairs_keep_momentum_through_a_sweep():
    """Without wall neighbours the sweep's velocity changes are pair terms of opposite sign (the
    neighbour's term carries m_i / m_j): total momentum is unchanged to rounding."""
    sim = _prepared(0.3)
    n, a, nl = sim.pool.n, sim.pool.arrays, sim.neighbours
    plan = sweep_plan(sim.grid.cell, n, sim.grid.dims, sim.grid.reach, *sim.grid.occupied_cells())
    nl.wall_count[:n] = 0  # this state as if no wall were near (the pair cache's wall sums too)
    sim.solver.pairs.wall_sum[:n] = 0.0
    sim.solver.pairs.wall_up_sum[:n] = 0.0
    rng = np.random.default_rng(3)
    vel = a["velocity"][:n] + 0.2 * rng.standard_normal((n, 3))
    ksum = np.zeros(n)
    mass = a["mass"][:n]
    before = (mass[:, None] * vel).sum(axis=0)
    _sweep(sim, plan, vel, ksum, divergence=True)
    after = (mass[:, None] * vel).sum(axis=0)
    assert ksum.max() > 0
    scale = float((mass[:, None] * np.abs(vel - a["velocity"][:n])).sum())
    assert np.abs(after - before).max() <= 1e-9 * scale, (before, after)


def _solve_args(sim, dt: float = 2e-3):
    """``_jacobi``'s leading arguments (those before the warm start) for a constant-density solve of the
    prepared state, the step ``dt`` also its reference step."""
    c, nl, a, n = sim.solver.pairs, sim.neighbours, sim.pool.arrays, sim.pool.n
    return (n, c.index, nl.count, nl.wall_count, c.fluid, c.unit, c.wall, c.wall_up, c.wall_sum, c.wall_up_sum,
            c.wall_up_min, a["density"], sim.values["fluid.rest_density"], dt, dt, False, sim.solver.factor)


@pytest.mark.parametrize("sweep", ["jacobi", "gauss_seidel"])
def test_a_solve_stops_on_the_error_its_last_iteration_started_from(sweep):
    """An iteration whose starting error was already within tolerance is the last: no error pass after
    it (one a solve, 0.6-0.9 ms of the peer case's 25 ms step at 2 threads). Jacobi stops on the error pass
    before its last correction; Gauss-Seidel on the residual its last sweep met. With a least count of
    one and a tolerance above the first iteration's error, both stop after one iteration and report
    that error: the one a separate error pass of the starting state gives (Jacobi), or the first sweep
    itself returns (Gauss-Seidel)."""
    sim = _prepared(0.3)
    n, a = sim.pool.n, sim.pool.arrays
    dt = 2e-3
    args = _solve_args(sim, dt)
    vel0 = a["velocity"][:n].copy()
    if sweep == "jacobi":
        first = _residual(sim, vel0, np.zeros(n), False, dt)
    else:
        plan = sweep_plan(sim.grid.cell, n, sim.grid.dims, sim.grid.reach, *sim.grid.occupied_cells())
        first = _sweep(sim, plan, vel0.copy(), np.zeros(n), divergence=False, dt=dt)
    assert first > 0.0
    vel, ksum, k = vel0.copy(), np.zeros(n), np.zeros(n)
    rest = (np.zeros(n), 0.0, 1.5 * first, 1, 100, vel, ksum, k)  # no warm start; tolerance above `first`
    if sweep == "jacobi":
        iterations, error = _jacobi(*args, *rest)
    else:
        iterations, error = _gauss_seidel(*plan, numba.get_num_threads(), *args, a["mass"], 1.0 / a["mass"][:n],
                                          *rest)
    assert iterations == 1
    assert error == pytest.approx(first, rel=1e-12)
    assert ksum.max() > 0.0 and np.abs(vel - vel0).max() > 0.0  # the one iteration was applied


def _modes(sim, steps: int) -> list[tuple[bool, int, float]]:
    """(swept, iterations or sweeps, mean error left) of each step's constant-density solve."""
    out = []
    for _ in range(steps):
        sim.step()
        out.append((sim.solver.sweeping, sim.solver.iterations, sim.solver.density_error))
    return out


def test_auto_iterates_jacobi_until_a_solve_needs_more_than_its_least_then_sweeps_for_good():
    """``dfsph.sweep: auto`` on the collapsing dam break at a tight tolerance: Jacobi while each solve stops
    at its least iterations, sweeps from the step after the first that took more, and sweeps still after
    the tolerance is loosened live far past the error (going back made a tank at rest churn)."""
    sim = Simulation(case_scene("dfsph", 12).with_overrides({"dfsph.sweep": "auto", "dfsph.density_tolerance": 1e-4}))
    least = sim.values["dfsph.min_iterations"]
    tight = _modes(sim, 40)
    first = next(k for k, (_, iterations, _) in enumerate(tight) if iterations > least)
    assert 0 < first < 39
    assert not any(swept for swept, _, _ in tight[:first + 1])
    assert all(iterations == least for _, iterations, _ in tight[:first])
    assert all(swept for swept, _, _ in tight[first + 1:])
    sim.set("dfsph.density_tolerance", 0.05)
    loose = _modes(sim, 5)
    assert all(swept and iterations == least for swept, iterations, _ in loose)


def test_auto_where_jacobi_stops_at_its_least_iterations_is_jacobi_to_the_bit():
    """Where every Jacobi solve stops at its least iterations, ``auto`` never sweeps: the same run as
    ``jacobi``, every field to the bit."""
    runs = {}
    for sweep in ("jacobi", "auto"):
        sim = Simulation(case_scene("dfsph", 12).with_overrides({"dfsph.sweep": sweep, "dfsph.density_tolerance": 0.05}))
        modes = _modes(sim, 40)
        assert all(iterations == sim.values["dfsph.min_iterations"] for _, iterations, _ in modes)
        assert not any(swept for swept, _, _ in modes)
        runs[sweep] = {k: v[:sim.pool.n].copy() for k, v in sim.pool.arrays.items()}
    for name, values in runs["jacobi"].items():
        assert np.array_equal(values, runs["auto"][name]), name
