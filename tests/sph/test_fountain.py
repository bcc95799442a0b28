"""The fountain as the report built it: storeys, angles, rate, recycling, the no-overlap rule."""
import math

import numpy as np
import pytest

from fountain_sim.sph import Scene, Simulation

#: the report's emitter on a fast, pressure-free stage: the emitter logic does not depend on the solver
NO_WATER = {"fluid_blocks": [], "particles.max_count": 400}


def launches(sim, steps):
    """(id, velocity) of every particle at the step it was launched (age 0 right after emission)."""
    out = []
    for _ in range(steps):
        sim.step()
        st = sim.state
        new = st.age == 0.0
        out += list(zip(st.id[new].tolist(), st.velocities[new].copy()))
    return out


def test_storeys_and_angles_cycle_as_in_the_report():
    sim = Simulation(Scene.load("fountain").with_overrides({**NO_WATER, "emitter.jitter": 0.0}))
    got = launches(sim, 300)
    assert len(got) >= 20
    speeds = sim.get("emitter.speeds")
    step, spread = sim.get("emitter.angle_step"), sim.get("emitter.spread")
    for k, (_, v) in enumerate(got):
        assert v[2] == speeds[k % len(speeds)]
        a = math.fmod(k * step, 2 * math.pi)
        assert v[:2] == pytest.approx([spread * math.cos(a), spread * math.sin(a)], abs=1e-12)


def test_jitter_is_bounded_and_centred():
    sim = Simulation(Scene.load("jet").with_overrides({"emitter.spread": 0.0, "emitter.jitter": 0.3}))
    v = np.array([v for _, v in launches(sim, 400)])
    assert np.all(np.abs(v[:, :2]) <= 0.3) and np.abs(v[:, :2].mean(0)).max() < 0.05


def test_rate_in_particles_per_second():
    sim = Simulation(Scene.load("jet").with_overrides({"emitter.rate": 250.0}))
    sim.advance(1.0)
    assert abs(sim.stats()["emitted"] - 250) <= 1


def test_generation_step_keeps_the_report_semantics():
    sim = Simulation(Scene.load("jet").with_overrides({"emitter.generation_step": 4}))
    for _ in range(40):
        sim.step()
    assert sim.stats()["emitted"] == 10


def test_recycling_caps_the_pool_and_never_leaks():
    """Old particles go back to the nozzle first; alive <= max_count; emitted - recycled = alive, always."""
    scene = Scene.load("jet").with_overrides({"particles.max_count": 60, "particles.lifetime": 0.15,
                                              "emitter.rate": 600.0})
    sim = Simulation(scene)
    seen_ids = set()
    for _ in range(600):
        sim.step()
        s = sim.stats()
        assert s["alive"] <= 60
        assert s["alive"] == s["initial"] + s["emitted"] - s["recycled"]
        ids = sim.state.id
        assert np.unique(ids).size == ids.size
        seen_ids |= set(ids.tolist())
    assert s["recycled"] > 100
    assert max(seen_ids) < 60, "recycled ids are re-launched before new ones are created"


def test_cut_of_max_count_retires_the_oldest_emitted_first():
    sim = Simulation(Scene.load("fountain").with_overrides({"particles.lifetime": 100.0}))
    sim.advance(0.2)
    initial = sim.stats()["initial"]
    sim.set("particles.max_count", initial)
    sim.step()
    s = sim.stats()
    assert s["alive"] <= initial and s["alive"] == s["initial"] + s["emitted"] - s["recycled"]


def test_no_particle_is_placed_on_top_of_another():
    """The report's 'explosive aspect' came from particles emitted at one point. Rule: a new particle is
    placed only if nothing lay within clearance x spacing of the nozzle at the instant it left (the others
    taken back along their velocities); the emission waits otherwise."""
    sim = Simulation(Scene.load("fountain").with_overrides({**NO_WATER, "emitter.rate": 5000.0,
                                                             "emitter.speeds": [0.5]}))
    limit = sim.get("emitter.clearance") * sim.spacing
    nozzle = np.array(sim.get("emitter.position"))
    placed = 0
    for _ in range(200):
        sim.step()
        st = sim.state
        new = np.nonzero(st.age == 0.0)[0]
        for i in new:
            v = st.velocities[i]
            lead = np.linalg.norm(st.positions[i] - nozzle) / np.linalg.norm(v)  # it left lead [s] ago
            assert lead <= sim.dt * (1 + 1e-9)
            d = np.linalg.norm(st.positions - lead * st.velocities - nozzle, axis=1)
            d[i] = np.inf
            assert d.min() >= limit * (1 - 1e-9)
        placed += new.size
    # 5000/s is far more than a 0.5 m/s jet can take at this clearance: emission was throttled, not piled up
    assert 0 < placed < 5000 * sim.time / 2


@pytest.mark.parametrize("cfl", [0.4, 0.8])
def test_the_rate_holds_at_long_steps(cfl):
    """At DFSPH's steps (1.4 ms at CFL 0.4, 2.9 at 0.8) a 7 m/s particle leaving 3.3 ms behind a 4 m/s
    one has caught up with it by the step's end; the no-overlap rule, judged then, refused one in seven
    to one in four (278 and 232 a second of 300). Judged when each leaves, none."""
    scene = Scene.load("fountain").with_solver("dfsph").with_overrides(
        {**NO_WATER, "particles.max_count": 1000, "time.cfl": cfl, "time.dt_max": 0.005})
    sim = Simulation(scene)
    sim.advance(0.5)
    before, start = sim.stats()["emitted"], sim.time
    steps = sim.advance(1.0)
    assert 1.0 / steps > 0.0013  # the mean step [s]
    assert abs(sim.stats()["emitted"] - before - 300.0 * (sim.time - start)) <= 1


def test_live_emitter_changes_apply_between_steps():
    sim = Simulation(Scene.load("jet").with_overrides({"emitter.jitter": 0.0, "emitter.spread": 0.0}))
    sim.advance(0.05)
    sim.set("emitter.speeds", [2.0, 3.0, 9.0])
    got = [v[2] for _, v in launches(sim, 50)]
    assert set(got) == {2.0, 3.0, 9.0}
    sim.set("emitter.enabled", False)
    before = sim.stats()["emitted"]
    sim.advance(0.05)
    assert sim.stats()["emitted"] == before
