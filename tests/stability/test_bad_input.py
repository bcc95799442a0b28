"""Bad input never hurts: property tests over random valid values (no NaN, bounded energy) and over
malformed input to the scene loader and to every live setting (a SettingError naming the key, never
another exception, nothing changed). Hypothesis runs derandomised with a bounded number of examples,
so CI sees the same cases every time."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings, strategies as st

from stability_cases import make, rows_by_id
from fountain_sim.settings import SettingError
from fountain_sim.sph import Scene, SceneError
from fountain_sim.sph.invariants import Invariants

FUZZ = settings(max_examples=12, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])

#: malformed values of every sort; some happen to be valid for some settings (True for a bool)
BAD_VALUES = [None, "text", "", b"bytes", [], {}, {"a": 1}, (), math.nan, math.inf, -math.inf, 1e300, -1e300,
              -1.0, 0, 1, True, False, [math.nan], [1.0] * 7, [1.0, 2.0], ["a", "b", "c"], [None, None, None],
              object(), 1 + 2j, np.array([1.0, 2.0, 3.0]), np.float64(math.nan), np.int64(-5), "1e3", [[1.0]]]


def fountain(**overrides):
    return make("fountain", "wcsph", **{"fluid.spacing": 0.05, **overrides})


def fingerprint(sim) -> tuple:
    rows = rows_by_id(sim)
    return (dict(sim.values), sim.time, sim.step_index, sim.pool.n, sim.pool.capacity,
            sim.state.positions[rows].tobytes(), sim.state.velocities[rows].tobytes())


# ------------------------------------------------------------------------------ random valid values
live_values = st.fixed_dictionaries({
    "gravity": st.lists(st.floats(-50.0, 50.0), min_size=3, max_size=3),
    "fluid.stiffness": st.floats(1e3, 1e7),
    "fluid.viscosity": st.floats(0.0, 0.05),  # above ~0.1 m^2/s: the viscous-dt engine bug (test_hard_cases)
    "emitter.speeds": st.lists(st.floats(0.0, 20.0), min_size=1, max_size=3),
    "emitter.rate": st.floats(0.0, 5000.0),
    "emitter.spread": st.floats(0.0, 5.0),
    "emitter.jitter": st.floats(0.0, 1.0),
    "emitter.angle_step": st.floats(0.0, 1000.0),
    "time.cfl": st.floats(0.05, 0.6),
})


@FUZZ
@given(start=live_values, jump=live_values, solver=st.sampled_from(["wcsph", "dfsph"]))
def test_random_valid_values_give_no_nan_and_bounded_energy(start, jump, solver):
    """Start with random valid values, run, set other random valid values live, run on: every published
    state is finite and inside the domain, and energy stays within its budget (2 %), or the guard
    paused saying why."""
    from stability_cases import SOLVERS
    if solver not in SOLVERS:
        solver = "wcsph"
    own = {k: v for k, v in start.items() if k != "fluid.stiffness" or solver == "wcsph"}
    sim = make("fountain", solver, **{"fluid.spacing": 0.05, **own})
    inv = Invariants(sim, density_bound=math.inf, rel_tol=0.02, clamp=False)
    for phase in (0, 1):
        if phase:
            for key, value in jump.items():
                if key in sim.values:
                    old = sim.get(key)
                    sim.set(key, value)
                    inv.changed(key, old)
        for _ in range(60):
            if sim.step() == 0.0:
                assert sim.stats()["paused_reason"]
                event("paused: " + sim.stats()["paused_reason"].split(": ")[1].split(" ")[0])
                break
            inv.check()
        else:
            event(f"phase {phase} ran all steps, {sim.stats()['rollbacks']} rollbacks so far")
    assert np.isfinite(sim.state.positions).all() and np.isfinite(sim.state.velocities).all()


# ------------------------------------------------------------------------------ malformed settings
def test_every_setting_rejects_malformed_values_clearly_and_changes_nothing():
    sim = fountain()
    sim.advance(0.02)
    for setting in sim.settings():
        for value in BAD_VALUES:
            before = fingerprint(sim)
            try:
                sim.set(setting.key, value)
            except SettingError as e:
                assert e.key.startswith(setting.key), (setting.key, value, str(e))
                assert setting.key in str(e) and e.allowed and e.allowed in str(e), str(e)
                after = fingerprint(sim)
                assert before[0] == after[0] and before[1:] == after[1:], (setting.key, value)
                continue
            # accepted: then it was valid, and the simulation still runs cleanly
            assert sim.get(setting.key) == setting.validate(value), (setting.key, value)
            assert sim.step() > 0.0 and np.isfinite(sim.state.positions).all(), (setting.key, value)
            sim.set(setting.key, before[0][setting.key])


@pytest.mark.parametrize("key", ["emitter.rat", "nonsense", "", "fluid", "gravity.x", None, 3, ("a",)])
def test_unknown_setting_keys_are_named(key):
    sim = fountain()
    before = fingerprint(sim)
    with pytest.raises(SettingError) as e:
        sim.set(key, 1.0)
    assert str(key) in str(e.value)
    assert fingerprint(sim)[1:] == before[1:]


def test_reset_only_settings_say_how_to_change_them():
    sim = fountain()
    with pytest.raises(SettingError, match="with_overrides"):
        sim.set("fluid.spacing", 0.04)
    assert sim.spacing == 0.05


@pytest.mark.parametrize("seconds", [math.nan, math.inf, -1.0, "abc", None, True])
def test_advance_rejects_bad_durations(seconds):
    sim = fountain()
    before = fingerprint(sim)
    with pytest.raises(SettingError, match="seconds"):
        sim.advance(seconds)
    assert fingerprint(sim)[1:] == before[1:]


# ------------------------------------------------------------------------------ malformed scenes
KEYS = sorted(set(Scene.load("fountain").to_dict()) | {"emitter", "fluid", "floor", "time", "particles"})
leaf = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True, allow_infinity=True),
                 st.text(max_size=8), st.sampled_from([1e300, -1e300, math.nan, math.inf]))
tree = st.recursive(leaf, lambda kids: st.one_of(
    st.lists(kids, max_size=4),
    st.dictionaries(st.one_of(st.sampled_from(["type", "min", "max", "depth", "radius", "center", "height",
                                               "stiffness", "spacing", "rate", "speeds", "x"]), st.text(max_size=5)),
                    kids, max_size=4)), max_leaves=12)


@FUZZ
@given(data=st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=8)), tree, max_size=6))
def test_random_scene_mappings_load_or_fail_with_a_scene_error(data):
    try:
        scene = Scene.from_dict(data)
    except SceneError as e:
        assert e.key is not None and str(e).startswith(f"{e.key}: ")
        return
    assert isinstance(scene, Scene)


@FUZZ
@given(text=st.text(max_size=200))
def test_random_yaml_text_loads_or_fails_with_a_scene_error(text):
    try:
        Scene.from_yaml(text)
    except SceneError as e:
        assert str(e).startswith(f"{e.key}: ")


def leaves(data, path=()):
    """(path, value) of every leaf of a nested scene mapping."""
    if isinstance(data, dict):
        for k, v in data.items():
            yield from leaves(v, path + (k,))
    elif isinstance(data, list) and data and isinstance(data[0], (dict, list)):
        for i, v in enumerate(data):
            yield from leaves(v, path + (i,))
    else:
        yield path, data


def replaced(data, path, value):
    import copy
    out = copy.deepcopy(data)
    node = out
    for k in path[:-1]:
        node = node[k]
    node[path[-1]] = value
    return out


def dotted(path) -> str:
    text = ""
    for k in path:
        text += f"[{k}]" if isinstance(k, int) else (f".{k}" if text else str(k))
    return text


@pytest.mark.parametrize("scene", Scene.builtin_names())
def test_every_scene_entry_rejects_malformed_values_naming_it(scene):
    """Each leaf of each built-in scene, replaced by each malformed value: the scene loads (the value was
    valid there) or the SceneError names that entry (for ``solver`` and ``effects``, possibly a key the
    change made invalid)."""
    data = Scene.load(scene).to_dict()
    bad = [v for v in BAD_VALUES if not isinstance(v, (np.ndarray, object.__class__)) or v is None] + ["text"]
    checked = 0
    for path, _ in leaves(data):
        if path[-1] in ("name", "description"):
            continue
        for value in bad:
            if path[-1] == "type" and isinstance(value, (list, dict)):
                continue  # crashes today: test_an_unhashable_item_type_is_a_scene_error
            try:
                Scene.from_dict(replaced(data, path, value))
            except SceneError as e:
                checked += 1
                if path[0] in ("solver", "effects"):  # another solver or effect list makes other keys invalid
                    continue
                name = dotted(path)
                assert e.key == name or e.key.startswith(name) or name.startswith(e.key), (e.key, name, value)
    assert checked > 50


@pytest.mark.parametrize("section", ["boundaries", "fluid_blocks"])
@pytest.mark.parametrize("value", [["box"], {"box": 1}])
def test_an_unhashable_item_type_is_a_scene_error(section, value):
    data = Scene.load("hydrostatic_tank").to_dict()
    data[section][0]["type"] = value
    with pytest.raises(SceneError, match=rf"{section}\[0\]\.type"):
        Scene.from_dict(data)
