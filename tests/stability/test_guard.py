"""The step guard (fountain_sim.sph.guard): exact snapshots, rollback and retry, pause.

Faults are injected by real effects registered for the test (the Effect interface every force uses):
one that writes NaN into the acceleration, one that blows up above a critical dt as an explicit
scheme past its stability limit does. Their counters are lists, which a rollback does not restore
(it restores components' plain-number state), so a fault can be made to fire once.
"""
from __future__ import annotations

import logging
import math

import numpy as np
import pytest

from stability_cases import make, rows_by_id
from fountain_sim.sph import Scene, effects
from fountain_sim.sph.guard import Snapshot, scan_state


class NanOnce(effects.Effect):
    """NaN acceleration on particle 0 at step ``AT`` for the first ``TIMES`` tries."""

    name = "test_nan"
    AT = 5
    TIMES = [1]

    def __init__(self, sim):
        super().__init__(sim)
        self.fired = [0]

    def accelerate(self):
        if self.sim.step_index == self.AT and self.fired[0] < self.TIMES[0]:
            self.fired[0] += 1
            self.sim.pool.arrays["acceleration"][0, 2] = math.nan


class UnstableAbove(effects.Effect):
    """Kicks a particle to 1 km/s when dt exceeds ``DT_CRIT`` [s] (from step ``FROM`` on). Used in the
    wall-less jet scene: the walls' no-tunnelling guard would undo the kick (it looks back dt v)."""

    name = "test_unstable"
    DT_CRIT = 1e-4
    FROM = 10

    def after_integration(self, dt):
        if self.sim.step_index >= self.FROM and dt > self.DT_CRIT and self.sim.pool.n:
            self.sim.pool.arrays["velocity"][0] = (0.0, 0.0, 1e3)


@pytest.fixture
def faulty(monkeypatch):
    def build(effect, scene="fountain"):
        monkeypatch.setitem(effects.EFFECTS, effect.name, effect)
        import fountain_sim.sph.scene as scene_module
        monkeypatch.setitem(scene_module.EFFECTS, effect.name, effect)
        base = Scene.load(scene)
        return make(base, base.solver, **{"fluid.spacing": 0.05, "effects": base.effects + [effect.name]})
    return build


def state_by_id(sim):
    rows = rows_by_id(sim)
    return {k: np.array(v[rows]) for k, v in sim.state.items()}


def test_scan_state_finds_each_problem():
    pos = np.zeros((4, 3))
    vel = np.zeros((4, 3))
    vel[2] = [3.0, 4.0, 0.0]
    rho = np.array([1000.0, 1500.0, 900.0, 1000.0])
    assert scan_state(pos, vel, rho, 4, 1000.0, True) == (-1, 25.0, 0.5, 1)
    vel[3, 1] = math.inf
    assert scan_state(pos, vel, rho, 4, 1000.0, False)[0] == 3
    assert scan_state(pos, vel, rho, 3, 1000.0, False)[0] == -1  # only the first n rows


def test_restore_then_replay_is_bit_identical(solver):
    """Snapshot, 20 steps, restore, 20 steps again: the same particles, emitter, rng and counters."""
    sim = make("fountain", solver, **{"fluid.spacing": 0.05, "emitter.jitter": 0.5})
    sim.advance(0.05)
    snap = Snapshot()
    snap.save(sim)
    for _ in range(20):
        sim.step()
    first, first_stats = state_by_id(sim), sim.stats()
    snap.restore(sim)
    for _ in range(20):
        sim.step()
    again, again_stats = state_by_id(sim), sim.stats()
    assert first_stats["emitted"] > 0
    for key in first:
        assert np.array_equal(first[key], again[key]), key
    for key in ("time", "step", "alive", "emitted", "recycled", "kinetic_energy", "wall_collisions"):
        assert first_stats[key] == again_stats[key], key


def test_a_transient_nan_is_rolled_back_and_retried(faulty, caplog):
    sim = faulty(NanOnce)
    caplog.set_level(logging.WARNING, logger="fountain_sim.sph.guard")
    steps = [sim.step() for _ in range(10)]
    stats = sim.stats()
    assert stats["rollbacks"] == 1 and not stats["paused"]
    assert all(dt > 0 for dt in steps) and stats["step"] == 10
    assert steps[5] < steps[4]  # the retry took a smaller step
    assert np.isfinite(sim.state.positions).all()
    assert any("non-finite" in r.getMessage() and "rolled back" in r.getMessage() for r in caplog.records)


def test_a_dt_dependent_blow_up_is_stepped_under(faulty):
    """Retries halve dt until the step is stable; the guard then lets dt grow back gradually, so the
    blow-up costs a rollback now and then, never a pause."""
    sim = faulty(UnstableAbove, scene="jet")
    taken = [sim.step() for _ in range(80)]
    stats = sim.stats()
    assert not stats["paused"], stats["paused_reason"]
    assert 1 <= stats["rollbacks"] < 40
    assert max(taken[:UnstableAbove.FROM]) > UnstableAbove.DT_CRIT
    assert max(taken[UnstableAbove.FROM:]) <= UnstableAbove.DT_CRIT
    assert stats["max_speed"] < 100.0


def test_a_persistent_fault_pauses_with_the_reason_and_the_last_good_state(faulty, caplog):
    NanOnce.TIMES[0] = 1000
    try:
        sim = faulty(NanOnce)
        for _ in range(NanOnce.AT):
            sim.step()
        before = state_by_id(sim)
        t = sim.time
        caplog.set_level(logging.WARNING, logger="fountain_sim.sph.guard")
        assert sim.step() == 0.0
        stats = sim.stats()
        assert stats["paused"] and "non-finite" in stats["paused_reason"]
        assert f"step {NanOnce.AT}" in stats["paused_reason"]
        assert stats["rollbacks"] == sim.guard.max_retries + 1
        assert sim.time == t and stats["step"] == NanOnce.AT
        after = state_by_id(sim)
        for key in before:
            assert np.array_equal(before[key], after[key]), key
        assert sim.advance(0.1) == 0 and sim.time == t
        assert any("paused" in r.getMessage() for r in caplog.records)
    finally:
        NanOnce.TIMES[0] = 1
    sim.effects[-1].fired[0] = 10 ** 6  # the fault is gone
    sim.guard.resume()
    assert sim.step() > 0.0 and not sim.stats()["paused"]


def test_the_simulation_steps_under_its_guard_and_reset_clears_a_pause(faulty):
    NanOnce.TIMES[0] = 1000
    try:
        sim = faulty(NanOnce)
        assert sim.advance(1.0) == NanOnce.AT  # advance stops at the pause, time stays where it paused
        stats = sim.stats()
        assert stats["paused"] and stats["paused_reason"] and stats["step"] == NanOnce.AT
        assert stats["time"] < 1.0
    finally:
        NanOnce.TIMES[0] = 1
    sim.reset()
    stats = sim.stats()
    assert not stats["paused"] and stats["paused_reason"] is None and stats["rollbacks"] == 0


def test_the_guard_pins_instead_of_copying_and_refuses_a_step_that_skips_the_reorder():
    """The guard's snapshot of a grid scene is the pool's buffer set the step started from (no copy);
    a rollback switches back to it. A step that wrote the pool without reordering first would have
    overwritten that set, so the guard raises instead of rolling back into a corrupted state."""
    sim = make("dam_break", "wcsph", **{"fluid.spacing": 0.05})
    sim.step()
    start = sim.pool.current_set
    sim.step()
    assert sim.guard._before.pin == (sim.pool, start) and sim.guard._before.buffers == {}
    assert sim.pool.current_set != start
    sim.update_neighbours = lambda: None  # a step that forgets the grid stage
    with pytest.raises(RuntimeError, match="did not reorder the pool"):
        sim.step()
