"""Scene loading and validation: every problem is a SceneError naming the key and what is allowed."""
import pytest

from fountain_sim.settings import SettingError
from fountain_sim.sph import Scene, SceneError, Simulation

MINIMAL = """
name: tiny
domain: {min: [0, 0, 0], max: [1, 1, 1]}
fluid: {spacing: 0.1, stiffness: 1000}
solver: wcsph
effects: [gravity]
"""


def error_of(text: str) -> SceneError:
    with pytest.raises(SceneError) as info:
        Scene.from_yaml(text)
    return info.value


def test_builtin_scenes_load():
    names = Scene.builtin_names()
    assert {"fountain", "dam_break", "hydrostatic_tank", "jet"} <= set(names)
    for name in names:
        scene = Scene.load(name)
        assert scene.name == name


def test_scene_error_is_a_setting_error():
    assert issubclass(SceneError, SettingError)


def test_broken_yaml():
    e = error_of("fluid: {spacing: [0.1\nsolver: wcsph")
    assert e.key == "scene" and "line" in str(e)


def test_not_a_mapping():
    assert error_of("- 1\n- 2").key == "scene"


def test_misspelt_key_gets_a_suggestion():
    e = error_of(MINIMAL.replace("stiffness", "stifness"))
    assert e.key == "fluid.stifness" and "fluid.stiffness" in str(e)
    e = error_of(MINIMAL + "emiter: {rate: 3}\n")
    assert e.key == "emiter" and "'emitter'" in str(e)


def test_wrong_type_and_out_of_range_name_key_and_allowed():
    e = error_of(MINIMAL.replace("spacing: 0.1", "spacing: fast"))
    assert e.key == "fluid.spacing" and "allowed" in str(e) and "m" in e.allowed
    e = error_of(MINIMAL.replace("spacing: 0.1", "spacing: -1"))
    assert e.key == "fluid.spacing" and "out of range" in str(e)
    e = error_of(MINIMAL + "gravity: [0, 0]\n")
    assert e.key == "gravity" and "3 numbers" in e.allowed


def test_unknown_solver_effect_and_geometry():
    e = error_of(MINIMAL.replace("solver: wcsph", "solver: wcpsh"))
    assert e.key == "solver" and "wcsph" in str(e)
    e = error_of(MINIMAL.replace("[gravity]", "[gravity, viscocity]"))
    assert e.key == "effects[1]" and "'viscosity'" in str(e)
    e = error_of(MINIMAL + "boundaries:\n  - {type: bassin, radius: 1}\n")
    assert e.key == "boundaries[0].type" and "basin" in str(e)
    e = error_of(MINIMAL + "boundaries:\n  - {type: basin, center: [0, 0, 0], radius: 1}\n")
    assert e.key == "boundaries[0].height" and "missing" in str(e)
    e = error_of(MINIMAL + "boundaries:\n  - {type: basin, center: [0, 0, 0], radius: 1, height: 1, hieght: 2}\n")
    assert e.key == "boundaries[0].hieght" and "'height'" in str(e)


def test_setting_of_an_unused_component_is_named():
    e = error_of(MINIMAL + "floor: {height: 0.0}\n")
    assert e.key == "floor" and "effect 'floor'" in str(e)
    e = error_of(MINIMAL.replace("solver: wcsph", "solver: none"))
    assert e.key == "fluid.stiffness" and "solver 'wcsph'" in str(e)


def test_inconsistent_domain_and_missing_file():
    e = error_of(MINIMAL.replace("max: [1, 1, 1]", "max: [1, -1, 1]"))
    assert e.key == "domain.max"
    with pytest.raises(SceneError) as info:
        Scene.load("fountian")
    assert "'fountain'" in str(info.value)


def test_defaults_fill_in_and_overrides_revalidate():
    scene = Scene.from_yaml(MINIMAL)
    assert scene.values["fluid.rest_density"] == 1000.0
    assert scene.values["gravity"] == [0.0, 0.0, -9.81]
    finer = scene.with_overrides({"fluid.spacing": 0.05, "fluid.kernel": "wendland"})
    assert finer.values["fluid.spacing"] == 0.05 and scene.values["fluid.spacing"] == 0.1
    with pytest.raises(SceneError) as info:
        scene.with_overrides({"fluid.kernel": "gauss"})
    assert info.value.key == "fluid.kernel" and "cubic" in info.value.allowed


def test_round_trip_through_dict():
    for name in Scene.builtin_names():
        scene = Scene.load(name)
        again = Scene.from_dict(scene.to_dict())
        assert again.values == scene.values and again.boundaries == scene.boundaries


def test_initial_fluid_larger_than_pool_is_a_clear_error():
    scene = Scene.load("hydrostatic_tank").with_overrides({"particles.max_count": 10})
    with pytest.raises(SceneError) as info:
        Simulation(scene)
    assert info.value.key == "particles.max_count"


def test_with_solver_drops_only_the_old_solvers_settings():
    fountain = Scene.load("fountain").with_overrides({"emitter.rate": 120.0, "fluid.stiffness": 90000.0})
    dfsph = fountain.with_solver("dfsph", {"dfsph.density_tolerance": 0.0005})
    assert dfsph.solver == "dfsph" and "fluid.stiffness" not in dfsph.settings()
    assert dfsph.values["dfsph.density_tolerance"] == 0.0005 and dfsph.values["emitter.rate"] == 120.0
    assert dfsph.values["fluid.viscosity"] == fountain.values["fluid.viscosity"]
    assert dfsph.boundaries == fountain.boundaries and dfsph.effects == fountain.effects
    back = dfsph.with_solver("wcsph")  # what DFSPH dropped comes back as WCSPH's default
    assert back.values["fluid.stiffness"] == back.settings().get("fluid.stiffness").default
    with pytest.raises(SceneError, match=r"fluid.stiffness: is not a setting of solver 'dfsph' in scene 'fountain'"):
        fountain.with_solver("dfsph", {"fluid.stiffness": 1.0})
    with pytest.raises(SceneError, match=r"solver: unknown value 'sph'.*allowed: wcsph \| dfsph \| none"):
        fountain.with_solver("sph")
