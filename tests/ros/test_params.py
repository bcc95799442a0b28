"""Settings -> ROS parameter descriptors and values: derived from the declarations, checked by rclpy."""
from __future__ import annotations

import math

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from fountain_sim.ros import params
from fountain_sim.ros.sim_node import NODE_SETTINGS
from fountain_sim.settings import SettingError
from fountain_sim.sph import Scene


def _all_settings():
    found = {s.key: s for s in NODE_SETTINGS}
    for name in Scene.builtin_names():
        for s in Scene.load(name).settings():
            found.setdefault(s.key, s)
    return list(found.values())


SETTINGS = _all_settings()
BY_KEY = {s.key: s for s in SETTINGS}


def test_the_issue_parameters_are_all_declared():
    for key in ("emitter.rate", "emitter.speeds", "emitter.angle_step", "emitter.spread", "emitter.jitter",
                "emitter.enabled", "particles.max_count", "particles.lifetime", "fluid.stiffness",
                "fluid.viscosity", "gravity", "paused", "real_time_factor", "publish_rate", "scene"):
        assert key in BY_KEY, key


@pytest.mark.parametrize("setting", SETTINGS, ids=lambda s: s.key)
def test_descriptor_is_derived_from_the_setting(setting):
    d = params.descriptor(setting)
    assert d.name == setting.key
    assert d.type == params.ROS_TYPES[setting.kind]
    assert d.read_only == (not setting.live)
    assert setting.description in d.description and (setting.unit in d.description)
    assert d.additional_constraints == setting.allowed()
    if setting.kind == "float":
        (r,) = d.floating_point_range
        assert r.from_value == (-math.inf if setting.minimum is None else setting.minimum)
        assert r.to_value == (math.inf if setting.maximum is None else setting.maximum)
        assert not d.integer_range
    elif setting.kind == "int":
        (r,) = d.integer_range
        assert (r.from_value, r.to_value, r.step) == (setting.minimum, setting.maximum, 1)
    else:
        assert not d.floating_point_range and not d.integer_range


@pytest.mark.parametrize("setting", SETTINGS, ids=lambda s: s.key)
def test_default_round_trips_through_a_parameter(setting):
    p = params.to_parameter(setting, setting.default)
    assert p.type_.value == params.ROS_TYPES[setting.kind]
    assert params.from_ros(setting, p.value) == setting.default
    msg = p.to_parameter_msg()  # what goes over the wire
    assert params.from_ros(setting, rclpy.parameter.parameter_value_to_python(msg.value)) == setting.default


def test_values_parse_as_ros2_param_set_parses_them():
    parse = params.parse_yaml_value
    assert parse("300") == 300 and isinstance(parse("300"), int)
    assert parse("3.5") == 3.5 and parse("1e3") == "1e3"  # YAML 1.1: 1e3 without a dot is a string
    assert parse("true") is True and parse("False") is False
    assert parse("[4, 7]") == [4, 7] and parse("[1.5, 2.5]") == [1.5, 2.5]
    assert parse("[4, 7.5]") == "[4, 7.5]"  # mixed list: ros2 param sends the text
    assert parse("fountain") == "fountain" and parse("/tmp/a.yaml") == "/tmp/a.yaml"
    assert parse("a: b: c") == "a: b: c"  # YAML error: the text (ros2 param would crash)


def test_integer_is_accepted_for_a_double_parameter():
    rate = BY_KEY["emitter.rate"]
    p = params.coerce(rate, Parameter("emitter.rate", value=params.parse_yaml_value("300")))
    assert p.type_ == Parameter.Type.DOUBLE and p.value == 300.0 and isinstance(p.value, float)
    speeds = BY_KEY["emitter.speeds"]
    for text in ("[4, 7]", "[4.0, 7.5]", "[4, 7.5]"):
        p = params.coerce(speeds, Parameter("emitter.speeds", value=params.parse_yaml_value(text)))
        assert p.type_ == Parameter.Type.DOUBLE_ARRAY and all(isinstance(v, float) for v in p.value)


@pytest.mark.parametrize("key,text,expected", [
    ("emitter.rate", "-5", "emitter.rate: -5 is out of range (allowed: a number in ["),
    ("emitter.rate", "fast", "emitter.rate: expected a number, got str 'fast'"),
    ("emitter.rate", "true", "emitter.rate: expected a number, got bool True"),
    ("particles.max_count", "12.5", "particles.max_count: expected an integer"),
    ("gravity", "[0, 0]", "gravity: expected 3 values, got 2 (allowed: 3 numbers, each in ["),
    ("emitter.speeds", "[]", "emitter.speeds: expected at least 1 values"),
    ("emitter.enabled", "1", "emitter.enabled: expected a bool, got int 1 (allowed: true or false)"),
    ("real_time_factor", "0", "real_time_factor: 0 is out of range (allowed: a number in [0.001, 1000])"),
    ("fluid.eos", "linar", "did you mean 'linear'?"),
])
def test_rejections_name_the_key_and_the_allowed_values(key, text, expected):
    setting = BY_KEY[key]
    with pytest.raises(SettingError) as info:
        params.coerce(setting, Parameter(key, value=params.parse_yaml_value(text)))
    assert expected in str(info.value)
    if setting.kind in ("float", "int", "float[]"):
        assert "allowed:" in str(info.value)


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(context=context)
    n = Node("params_test", context=context)
    yield n
    n.destroy_node()
    rclpy.shutdown(context=context)


def test_rclpy_takes_the_descriptors_and_enforces_the_same_ranges(node):
    """Every setting declares cleanly; rclpy's own range check agrees with the Setting at the edges."""
    for s in SETTINGS:
        node.declare_parameter(s.key, params.to_parameter(s, s.default).value, params.descriptor(s))
        assert node.get_parameter(s.key).type_.value == params.ROS_TYPES[s.kind]
        assert node.describe_parameter(s.key).read_only == (not s.live)
    checked = 0
    for s in SETTINGS:
        if not s.live or s.kind not in ("float", "int") or s.maximum is None:
            continue
        top = params.to_parameter(s, s.maximum)
        assert node.set_parameters([top])[0].successful, s.key
        over = s.maximum + (1 if s.kind == "int" else max(abs(s.maximum) * 1e-3, 1e-3))
        with pytest.raises(SettingError):
            s.validate(over)
        result = node.set_parameters([Parameter(s.key, top.type_, type(top.value)(over))])[0]
        assert not result.successful and "out of range" in result.reason, s.key
        checked += 1
    assert checked >= 5
    read_only = next(s for s in SETTINGS if not s.live)
    result = node.set_parameters([params.to_parameter(read_only, read_only.default)])[0]
    assert not result.successful and "read-only" in result.reason


class _Node(params.SettingParameters, Node):
    SETTINGS = {s.key: s for s in SETTINGS if s.key in ("emitter.rate", "fluid.spacing")}

    def parameter_setting(self, name):
        return self.SETTINGS.get(name)


def test_the_mixin_coerces_validates_and_guards_read_only_values():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = _Node("mixin_test", context=context)
    try:
        for s in node.SETTINGS.values():
            node.declare_parameter(s.key, params.to_parameter(s, s.default).value, params.descriptor(s))
        ok = node.set_parameters([Parameter("emitter.rate", value=params.parse_yaml_value("300"))])[0]
        assert ok.successful and node.get_parameter("emitter.rate").value == 300.0
        bad = node.set_parameters_atomically([Parameter("emitter.rate", value=-1.0)])
        assert not bad.successful and bad.reason.startswith("emitter.rate: -1 is out of range (allowed:")
        assert node.get_parameter("emitter.rate").value == 300.0
        spacing = node.SETTINGS["fluid.spacing"]
        same = node.set_parameters([Parameter("fluid.spacing", value=spacing.default)])[0]
        assert same.successful  # a no-op set of a read-only parameter
        other = node.set_parameters([Parameter("fluid.spacing", value=0.5)])[0]
        assert other.reason == "fluid.spacing: is read-only (allowed: set it with -p or a --params-file at start)"
        assert node.set_parameters([Parameter("use_sim_time", value=True)])[0].successful  # rclpy's own
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
