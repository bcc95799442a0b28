"""Step assembly, API contract, determinism and conservation."""
import math

import numpy as np
import pytest

from fountain_sim.settings import SettingError
from fountain_sim.sph import Scene, Simulation

TINY_TANK = {"fluid.spacing": 0.05}


def tank(**overrides):
    return Simulation(Scene.load("hydrostatic_tank").with_overrides({**TINY_TANK, **overrides}))


def test_jet_never_builds_a_neighbour_grid():
    sim = Simulation(Scene.load("jet"))
    sim.advance(0.2)
    s = sim.stats()
    assert sim.grid is None and sim.neighbours is None and sim.walls is None
    assert s["calls"]["grid"] == 0 and s["calls"]["density"] == 0 and s["calls"]["pressure"] == 0
    assert s["calls"]["gravity"] == s["step"] and s["alive"] > 0
    assert "grid" not in s["stage_s"] and "density" not in s["stage_s"]


def test_unlisted_effects_do_no_work():
    """No viscosity in the scene: the viscosity kernel is never launched; listed, it runs every step."""
    plain = tank()
    plain.advance(0.01)
    assert "viscosity" not in plain.stats()["calls"]
    assert plain.stats()["effects"] == ["gravity", "artificial_viscosity"]
    viscous = Simulation(Scene.load("hydrostatic_tank").with_overrides(
        {**TINY_TANK, "effects": ["gravity", "viscosity"], "artificial_viscosity": None}))
    steps = viscous.advance(0.01)
    assert viscous.stats()["calls"]["viscosity"] == steps
    assert "artificial_viscosity" not in viscous.stats()["calls"]


def test_wcsph_adds_the_viscosity_in_its_pressure_pass_as_the_effect_would():
    """WCSPH absorbs the Laplacian viscosity into its pressure pass (one walk of the lists): the forces
    stage skips the effect, and the step's accelerations are those of the effect's own pass plus the
    plain pressure pass, to rounding."""
    from fountain_sim.sph.effects import Viscosity, _laplacian_viscosity
    from fountain_sim.sph.solvers.wcsph import pressure_acceleration

    sim = Simulation(Scene.load("dam_break").with_overrides(
        {"effects": ["gravity", "viscosity"], "artificial_viscosity": None, "fluid.viscosity": 0.5}))
    sim.advance(0.1)  # the column is collapsing: pressure under it, velocities differing pair by pair
    viscosity = next(e for e in sim.effects if isinstance(e, Viscosity))
    assert sim.absorbed == [viscosity] and viscosity not in sim._accelerating
    sim.update_neighbours()
    sim.compute_density()
    sim.apply_effects()
    sim.solver.pressure_acceleration()
    a, nl, b, n, g = sim.pool.arrays, sim.neighbours, sim.walls, sim.pool.n, sim.values["gravity"]
    fused = a["acceleration"][:n].copy()

    def plain_pressure(out):
        pressure_acceleration(a["position"], a["mass"], a["density"], a["pressure"], n, nl.nbr, nl.count,
                              sim.support, sim.kernel, b.position, b.psi, nl.wall_nbr, nl.wall_count, g[0], g[1],
                              g[2], out, sim.solver._scaled)

    without_viscosity = np.tile(np.asarray(g, dtype=float), (n, 1))
    plain_pressure(without_viscosity)
    apart = np.tile(np.asarray(g, dtype=float), (n, 1))
    _laplacian_viscosity(a["position"], a["velocity"], a["mass"], a["density"], n, nl.nbr, nl.count, sim.support,
                         0.5, apart)
    assert np.abs(apart - g).max() > 0.1  # the viscosity acts
    plain_pressure(apart)
    assert np.abs(without_viscosity - fused).max() > 0.1  # and the fused pass adds it
    np.testing.assert_allclose(fused, apart, rtol=0.0, atol=1e-12 * np.abs(apart).max())
    assert sim.stats()["calls"]["viscosity"] == sim.stats()["calls"]["pressure"]


def test_dfsph_takes_the_viscosity_from_weights_in_its_pair_rows_as_the_effect_would():
    """DFSPH absorbs the Laplacian viscosity: the pair fill stores each pair's weight and a pass over
    those rows gives the effect's own pass's acceleration, to float32 rounding; without the effect (or at
    nu = 0) the rows hold no weights."""
    from fountain_sim.sph.effects import Viscosity, _laplacian_viscosity, viscosity_from_rows

    viscous_scene = Scene.load("dam_break").with_overrides(
        {"effects": ["gravity", "viscosity"], "artificial_viscosity": None, "fluid.viscosity": 0.5})
    sim = Simulation(viscous_scene.with_solver("dfsph"))
    sim.advance(0.1)
    viscosity = next(e for e in sim.effects if isinstance(e, Viscosity))
    assert sim.absorbed == [viscosity] and viscosity not in sim._accelerating
    assert sim.stats()["calls"]["viscosity"] == sim.stats()["calls"]["density"] > 0
    sim.update_neighbours()
    sim.compute_density()
    sim.solver._buffers()
    sim.solver.pairs.update(sim, viscous=True)
    a, nl, c, n = sim.pool.arrays, sim.neighbours, sim.solver.pairs, sim.pool.n
    rows = np.zeros((n, 3))
    viscosity_from_rows(a["velocity"], n, c.index, nl.count, c.viscous, 0.5, rows)
    lists = np.zeros((n, 3))
    _laplacian_viscosity(a["position"], a["velocity"], a["mass"], a["density"], n, nl.nbr, nl.count, sim.support,
                         0.5, lists)
    assert np.abs(lists).max() > 0.1
    np.testing.assert_allclose(rows, lists, rtol=0.0, atol=1e-6 * np.abs(lists).max())
    sim.solver.pairs.update(sim)
    assert sim.solver.pairs.viscous is None
    plain = Simulation(Scene.load("dam_break").with_solver("dfsph"))
    plain.advance(0.02)
    assert "viscosity" not in plain.stats()["calls"] and plain.solver.pairs.viscous is None


def test_state_views_and_stats_contract():
    sim = Simulation(Scene.load("fountain"))
    sim.advance(0.02)
    st = sim.state
    n = sim.stats()["alive"]
    assert st.positions.shape == (n, 3) and st.velocities.shape == (n, 3)
    for name in ("density", "pressure", "age", "id"):
        assert st[name].shape == (n,)
    assert np.unique(st.id).size == n
    keys = {"time", "step", "dt", "step_wall_s", "alive", "emitted", "recycled", "capacity", "density_error_mean",
            "density_error_max", "kinetic_energy", "max_speed", "solver", "solver_iterations", "effects", "stage_s",
            "clamp_count", "rollbacks"}
    assert keys <= set(sim.stats())
    stages = sim.stats()["stage_s"]
    assert set(stages) >= {"grid", "density", "forces", "timestep", "pressure", "integration", "boundary", "emission",
                           "guard"}
    assert sum(stages.values()) <= sim.stats()["step_wall_s"]  # parts of the step, each timed once
    assert sim.particle_radius == pytest.approx(0.5 * sim.spacing)
    kinds = [g["type"] for g in sim.geometry()]
    assert kinds[:3] == ["domain", "basin", "nozzle"]


def test_advance_lands_on_the_requested_time():
    sim = tank()
    steps = sim.advance(0.0123)
    assert steps > 1 and sim.time == pytest.approx(0.0123, abs=1e-12)
    assert sim.advance(0.0) == 0


def test_advance_spreads_the_time_left_evenly():
    """advance() splits the time left over as many steps as its step needs instead of taking full steps
    and a short remainder, which a DFSPH solve reads as a pressure many times too high: the same number
    of steps, none shorter than (k - 1) / k of the free step, the last landing on the time exactly."""
    sim = Simulation(Scene.load("hydrostatic_tank").with_solver("dfsph").with_overrides(TINY_TANK))
    sim.advance(0.05)
    free = sim.dt
    taken = []
    step = sim.step

    def observed():
        dt = step()
        taken.append(dt)
        return dt

    sim.step = observed
    start = sim.time
    steps = sim.advance(3.4 * free)
    assert steps == len(taken) == 4, taken
    assert min(taken) >= 0.75 * free and max(taken) <= free * (1 + 1e-9), (taken, free)
    assert sim.time == pytest.approx(start + 3.4 * free, abs=1e-12)
    taken.clear()
    assert sim.advance(2.0 * free) == 2 and taken == pytest.approx([free, free], rel=1e-9)  # whole steps stay whole


def test_same_seed_same_trajectory_other_seed_differs():
    def run(seed):
        sim = Simulation(Scene.load("fountain").with_overrides({"emitter.jitter": 0.05}), seed=seed)
        sim.advance(0.05)
        order = np.argsort(sim.state.id)
        return sim.state.positions[order].copy()

    a, b, c = run(0), run(0), run(1)
    assert np.array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_pressure_force_conserves_momentum():
    """Symmetric pressure force: with no walls and no gravity, total momentum stays put (to round-off)."""
    scene = Scene.from_yaml("""
domain: {min: [-1, -1, -1], max: [1, 1, 1]}
fluid: {spacing: 0.05, stiffness: 50000}
solver: wcsph
effects: []
fluid_blocks: [{type: box, min: [-0.2, -0.2, -0.2], max: [0.2, 0.2, 0.2]}]
""")
    sim = Simulation(scene)
    rng = np.random.default_rng(0)
    sim.pool.arrays["position"][: sim.pool.n] += rng.uniform(-0.01, 0.01, (sim.pool.n, 3))
    sim.pool.arrays["velocity"][: sim.pool.n] = rng.normal(0, 0.5, (sim.pool.n, 3))
    m = sim.pool.arrays["mass"][: sim.pool.n]

    def momentum():
        return (sim.pool.arrays["mass"][: sim.pool.n, None] * sim.state.velocities).sum(0)

    p0 = momentum()
    sim.advance(0.02)
    scale = (m.sum() * 0.5)
    assert np.abs(momentum() - p0).max() < 1e-9 * scale
    assert sim.stats()["calls"]["pressure"] > 0 and sim.stats()["density_error_max"] > 0


def test_settings_gathered_from_components():
    sim = Simulation(Scene.load("fountain"))
    keys = set(sim.settings().keys())
    assert {"emitter.rate", "emitter.speeds", "particles.max_count", "fluid.stiffness", "fluid.viscosity",
            "gravity"} <= keys
    assert "artificial_viscosity.alpha" not in keys and "fluid.clamp_negative_pressure" in keys
    jet = Simulation(Scene.load("jet"))
    assert "fluid.stiffness" not in jet.settings() and "floor.height" in jet.settings()


def test_set_validates_and_rejects_without_change():
    sim = Simulation(Scene.load("fountain"))
    sim.set("emitter.rate", 120)
    assert sim.get("emitter.rate") == 120.0
    before = dict(sim.values)
    for key, value in [("emitter.rate", -1), ("emitter.speeds", []), ("gravity", [0, 0]), ("fluid.stiffness", "hard"),
                       ("emitter.rate", math.nan), ("emiter.rate", 3), ("fluid.spacing", 0.01)]:
        with pytest.raises(SettingError) as info:
            sim.set(key, value)
        assert info.value.key.startswith(key.split(".")[0][:4])
    assert sim.values == before
    with pytest.raises(SettingError) as info:
        sim.set("emiter.rate", 3)
    assert "emitter.rate" in str(info.value)


def test_live_changes_take_effect():
    sim = tank()
    sim.set("gravity", [0.0, 0.0, 0.0])
    sim.set("fluid.rest_density", 500.0)
    sim.step()
    assert sim.stats()["density_error_max"] < 0.5
    assert np.allclose(sim.pool.arrays["mass"][: sim.pool.n] * sim._lattice_sum, 500.0, rtol=0.01)
    sim.set("particles.max_count", sim.stats()["alive"] // 10)
    sim.step()
    assert sim.stats()["alive"] <= sim.get("particles.max_count")
    assert sim.stats()["alive"] == sim.stats()["initial"] + sim.stats()["emitted"] - sim.stats()["recycled"]


def test_reset_restores_scene_values_and_state():
    sim = tank()
    first = sim.state.positions.copy()
    sim.set("gravity", [0.0, 0.0, -20.0])
    sim.advance(0.01)
    sim.reset()
    assert sim.time == 0.0 and sim.get("gravity") == [0.0, 0.0, -9.81]
    assert np.array_equal(sim.state.positions, first)


def test_time_step_obeys_cfl_force_criterion_and_cap():
    """dt <= dt_max, dt <= cfl spacing / (c + v_max) and dt <= 0.25 sqrt(spacing / a_max) at every step."""
    sim = Simulation(Scene.load("dam_break"))
    c = sim.solver.sound_speed()
    for _ in range(50):
        vmax = float(np.linalg.norm(sim.state.velocities, axis=1).max())
        dt = sim.step()
        amax = float(np.linalg.norm(sim.pool.arrays["acceleration"][: sim.pool.n], axis=1).max())
        assert dt <= sim.get("time.dt_max")
        assert dt <= sim.get("time.cfl") * sim.spacing / (c + vmax) * (1 + 1e-12)
        assert dt <= 0.25 * math.sqrt(sim.spacing / amax) * (1 + 1e-12)
    sim.set("time.dt_max", 1e-5)
    assert sim.step() == pytest.approx(1e-5)


def test_numba_runs_on_its_tbb_layer():
    """fountain_sim installs tbb and preloads its library (fountain_sim/__init__.py), so numba's parallel
    loops run on TBB, whose workers join a loop 7-12 us late (OpenMP's sleeping ones: 60-80 us;
    ``fountain_bench loops``)."""
    import numba

    from fountain_sim.sph.simulation import wakeups_are_slow

    Simulation(Scene.load("dam_break")).step()
    assert numba.threading_layer() == "tbb"
    assert not wakeups_are_slow()


@pytest.mark.parametrize("solver", ["wcsph", "dfsph"])
@pytest.mark.parametrize("layer", ["tbb", "omp"])
def test_a_small_step_runs_on_one_thread(solver, layer, monkeypatch):
    """A step below its layer's limit (TBB_PARALLEL_MIN on TBB; on OpenMP, whose workers are slow to wake,
    the solver's parallel_min_particles: that rule is forced here, this environment runs TBB) runs on one
    thread whatever numba's thread count, so it gives the one-thread result bit for bit (more threads
    sum the density in another order), and numba's thread count is restored."""
    import numba

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.fail("this test needs numba to have at least 2 threads (NUMBA_NUM_THREADS)")
    from fountain_sim.sph import simulation

    if layer == "omp":
        monkeypatch.setattr(simulation, "wakeups_are_slow", lambda: True)
        scene = Scene.load("hydrostatic_tank").with_solver(solver)
    else:  # the 125-particle tank
        scene = Scene.load("hydrostatic_tank").with_solver(solver, {"fluid.spacing": 0.06})
    runs = []
    before = numba.get_num_threads()
    try:
        for threads in (1, 2):
            numba.set_num_threads(threads)
            sim = Simulation(scene)
            limit = sim.solver.parallel_min_particles if layer == "omp" else simulation.TBB_PARALLEL_MIN
            assert sim.pool.n < limit
            for _ in range(30):
                sim.step()
            assert numba.get_num_threads() == threads
            runs.append(sim.state.positions.copy())
    finally:
        numba.set_num_threads(before)
    assert np.array_equal(runs[0], runs[1])


def test_a_particle_without_neighbours_sets_the_step_by_its_own_reach():
    """Spray far from everything may move (support_factor - 1 - cfl) spacings a step instead of cfl
    (``Simulation.choose_dt``): a particle flying alone at 10 m/s gets dt = 0.6 spacing / 10 m/s here;
    one spacing above the water, with neighbours, the same speed gets the CFL step, 0.4 spacing / 10 m/s
    (DFSPH: no speed of sound in it; the divergence solve, which runs before the step is chosen, slows
    the particle with neighbours a little, hence 2 %)."""
    sim = Simulation(Scene.load("hydrostatic_tank").with_solver("dfsph"))  # support 2 spacings, cfl 0.4
    sim.step()
    s, cfl, sf = sim.spacing, sim.get("time.cfl"), sim.get("fluid.support_factor")
    top = int(np.argmax(sim.state.positions[:, 2]))
    lone = 0 if top != 0 else 1
    above = sim.state.positions[top] + [0.0, 0.0, s]
    for where, reach, rel in (([0.15, 0.15, 0.45], max(sf - 1.0 - cfl, cfl), 1e-9), (above, cfl, 0.02)):
        sim.pool.arrays["position"][lone] = where
        sim.pool.arrays["velocity"][lone] = [10.0, 0.0, 0.0]
        dt = sim.step()
        assert dt == pytest.approx(reach * s / 10.0, rel=rel), where


GLIDE = {"name": "glide", "domain": {"min": [-1.0, -1.0, -1.0], "max": [1.0, 1.0, 1.0]}, "solver": "dfsph",
         "fluid": {"spacing": 0.05}, "time": {"dt_max": 0.1},
         "fluid_blocks": [{"type": "box", "min": [0.0, 0.0, 0.0], "max": [0.3, 0.3, 0.3]}]}


def glide(rule: str) -> Simulation:
    """A 0.3 m block of DFSPH water (spacing 0.05 m, support 0.1 m, cfl 0.4) in an empty box, with this
    step's neighbours built and no acceleration: ``choose_dt`` is then the step the velocities set."""
    sim = Simulation(Scene.from_dict({**GLIDE, "time": {"dt_max": 0.1, "step_speed": rule}}))
    sim.update_neighbours()
    sim.compute_density()
    sim.pool.arrays["acceleration"][:sim.pool.n] = 0.0
    return sim


def test_the_closing_speed_rule_sizes_the_step_by_pairs_that_close_in():
    """``time.step_speed: closing``: a block gliding as one at 5 m/s, whose pairs close in at no speed, is
    held only so that pairs farther apart than 2 h end at least d_min = h - lone apart (lone: the
    (support_factor - 1 - cfl) spacings a particle without neighbours may move), (2 h - d_min) / 2 / 5 m/s,
    where the particle rule holds it to cfl spacings; two of its particles driven at each other at 1 m/s
    each set cfl spacing / 2 m/s; a block spreading out, every pair moving apart, only that bound at its
    fastest particle's speed (here dt_max)."""
    s, cfl, sf = 0.05, 0.4, 2.0
    h, lone = sf * s, (sf - 1.0 - cfl) * s
    d_min = h - lone
    for rule in ("particle", "closing"):
        sim = glide(rule)
        a, n = sim.pool.arrays, sim.pool.n
        a["velocity"][:n] = [5.0, 0.0, 0.0]
        glide_dt = cfl * s / 5.0 if rule == "particle" else (2.0 * h - d_min) / (2.0 * 5.0)
        assert sim.choose_dt(0.0) == pytest.approx(glide_dt, rel=1e-12), rule
        i = int(np.argmin(np.linalg.norm(a["position"][:n] - [0.15, 0.15, 0.15], axis=1)))
        j = int(sim.neighbours.nbr[i, 0])
        d = (a["position"][j] - a["position"][i]) / np.linalg.norm(a["position"][j] - a["position"][i])
        a["velocity"][:n] = 0.0
        a["velocity"][i], a["velocity"][j] = d, -d  # 1 m/s each, along the line between them
        expected = cfl * s / (2.0 if rule == "closing" else 1.0)
        assert sim.choose_dt(0.0) == pytest.approx(expected, rel=1e-9), rule
        a["velocity"][:n] = 2.0 * (a["position"][:n] - [0.15, 0.15, 0.15])  # spreading out: no pair closes in
        fastest = np.linalg.norm(a["velocity"][:n], axis=1).max()
        spread_dt = cfl * s / fastest if rule == "particle" else min(0.1, (2.0 * h - d_min) / (2.0 * fastest))
        assert sim.choose_dt(0.0) == pytest.approx(spread_dt, rel=1e-9), rule


@pytest.mark.parametrize("offset", [0.0, 0.03, 0.06, 0.08])
def test_closing_speeds_follow_pairs_that_are_not_yet_neighbours(offset):
    """Two particles flying at each other at 10 m/s each from 1.5 h apart, away from the water, have no
    neighbours: with closing speeds the step ends where they would come within d_min = h - lone of each
    other on their straight paths (head on: (1.5 h - d_min) / 20 m/s, past the lone bound's lone / 10
    m/s), later for a pair passing side by side ``offset`` apart (its closest approach), and not at all
    for one passing farther than d_min apart (the bound of pairs beyond 2 h, (2 h - d_min) / 20 m/s);
    every unseen pair of the block keeps at least d_min over that step (checked pair by pair)."""
    s, cfl, sf = 0.05, 0.4, 2.0
    h, lone = sf * s, (sf - 1.0 - cfl) * s
    d_min = h - lone
    sim = glide("closing")
    a, n = sim.pool.arrays, sim.pool.n
    a["velocity"][:n] = 0.0
    i, j = 0, 1
    a["position"][i] = [-0.6, 0.0, 0.0]
    a["position"][j] = [-0.6 + 1.5 * h, offset, 0.0]
    a["velocity"][i], a["velocity"][j] = [10.0, 0.0, 0.0], [-10.0, 0.0, 0.0]
    sim.update_neighbours()
    sim.compute_density()
    a = sim.pool.arrays
    dt = sim.choose_dt(0.0)
    far = (2.0 * h - d_min) / 20.0
    if offset < d_min:  # they would come within d_min: where, on x(t) = 1.5 h - 20 t, x^2 + offset^2 = d_min^2
        expected = (1.5 * h - np.sqrt(d_min ** 2 - offset ** 2)) / 20.0
    else:
        expected = far
    assert dt == pytest.approx(min(expected, far), rel=1e-9)
    assert dt > lone / 10.0
    x, v = a["position"][:n], a["velocity"][:n]
    for t in np.linspace(0.0, dt, 11):
        gap = np.linalg.norm((x + t * v)[:, None] - (x + t * v)[None], axis=2)
        unseen = np.linalg.norm(x[:, None] - x[None], axis=2) >= h
        assert gap[unseen].min() >= d_min * (1 - 1e-9)
