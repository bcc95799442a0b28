"""Settings as ROS 2 parameters: descriptors derived from ``Setting``, values in and out.

Every ROS parameter of the nodes is a ``Setting`` (engine settings from ``sim.settings()``, node
settings declared in the node): its type, description, range and read-only flag come from the
declaration and nowhere else. Values that arrive from ``ros2 param set`` (parsed as YAML, so ``300``
is an integer and ``[4, 7]`` an integer array) are coerced to the declared kind and validated by
``Setting.validate``; a rejection is the ``SettingError`` text, which names the allowed values.
"""
from __future__ import annotations

import math
from typing import Any

import yaml
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.parameter import Parameter, get_parameter_value, parameter_value_to_python

from ..settings import Setting, SettingError

#: Setting kind -> ROS parameter type.
ROS_TYPES = {
    "float": ParameterType.PARAMETER_DOUBLE,
    "int": ParameterType.PARAMETER_INTEGER,
    "bool": ParameterType.PARAMETER_BOOL,
    "str": ParameterType.PARAMETER_STRING,
    "float[]": ParameterType.PARAMETER_DOUBLE_ARRAY,
}
_INT64 = (-(2 ** 63), 2 ** 63 - 1)


def descriptor(setting: Setting, read_only_note: str = "read-only: set it with -p or a --params-file at start"
               ) -> ParameterDescriptor:
    """The ParameterDescriptor of ``setting``: type, description with unit (and ``read_only_note`` when
    it is not live), range, read-only."""
    unit = f" [{setting.unit}]" if setting.unit else ""
    text = setting.description + unit
    if not setting.live:
        text += f"; {read_only_note}"
    d = ParameterDescriptor(name=setting.key, type=ROS_TYPES[setting.kind], description=text,
                            additional_constraints=setting.allowed(), read_only=not setting.live)
    if setting.kind == "float":
        lo = -math.inf if setting.minimum is None else float(setting.minimum)
        hi = math.inf if setting.maximum is None else float(setting.maximum)
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    elif setting.kind == "int":
        lo = _INT64[0] if setting.minimum is None else int(math.ceil(setting.minimum))
        hi = _INT64[1] if setting.maximum is None else int(math.floor(setting.maximum))
        d.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    return d


def from_ros(setting: Setting, value: Any) -> Any:
    """A value as ROS delivers it (Python scalar, list or array.array) -> validated setting value.

    Integers are accepted for float settings and integer arrays for ``float[]`` (YAML ``300``,
    ``[4, 7]``), and for ``float[]`` also the string ``ros2 param`` sends for a mixed list such as
    ``[4, 7.5]``; an empty array of any ROS array type is an empty list. Raises ``SettingError``.
    """
    if setting.kind == "float[]":
        if isinstance(value, str):  # YAML gives a mixed list like [4, 7.5] to ROS as the string itself
            try:
                parsed = yaml.safe_load(value)
            except yaml.YAMLError:
                parsed = None
            value = parsed if isinstance(parsed, list) else value
        elif hasattr(value, "__len__") and not isinstance(value, bytes):
            value = list(value)
    return setting.validate(value)


def to_parameter(setting: Setting, value: Any) -> Parameter:
    """An rclpy Parameter of the declared type holding the (already valid) ``value``."""
    kind = setting.kind
    if kind == "float":
        value = float(value)
    elif kind == "int":
        value = int(value)
    elif kind == "float[]":
        value = [float(v) for v in value]
    return Parameter(setting.key, Parameter.Type(ROS_TYPES[kind]), value)


def coerce(setting: Setting, parameter: Parameter) -> Parameter:
    """``parameter`` as the declared type, validated; raises ``SettingError`` naming the allowed values."""
    if parameter.type_ == Parameter.Type.NOT_SET:
        raise SettingError(setting.key, "cannot be unset", setting.allowed())
    return to_parameter(setting, from_ros(setting, parameter.value))


def parse_yaml_value(text: str) -> Any:
    """A command-line value parsed exactly as ``ros2 param set`` does: YAML, a mixed list or anything
    YAML cannot read is the string itself (where ``ros2 param`` would crash on a YAML scanner error)."""
    try:
        return parameter_value_to_python(get_parameter_value(text))
    except yaml.YAMLError:
        return text


def given_overrides(node) -> dict[str, Any]:
    """Values given with --params-file / -p for ``node``, to validate before declaring (so ``300`` for a
    double works and a bad value is refused naming its range). rclpy keeps them in the node and has no
    public accessor: this is the one place that reads them."""
    return {name: p.value for name, p in getattr(node, "_parameter_overrides", {}).items()}


class SettingParameters:
    """Mixin for an rclpy ``Node`` whose parameters are ``Setting`` objects (``parameter_setting``).

    Every set, from the parameter services or the node itself, is coerced to the declared type and
    validated first, so the reason of a rejection is the ``SettingError`` text, and ``300`` is fine for a
    double. A read-only parameter may be "set" to the value it has (a dump loads back); any other
    value is refused with ``READ_ONLY_HINT``.
    """

    READ_ONLY_HINT = "set it with -p or a --params-file at start"

    def parameter_setting(self, name: str) -> Setting | None:
        """The declaration behind parameter ``name``, or None for parameters rclpy owns (use_sim_time)."""
        return None

    def set_parameters(self, parameter_list: list[Parameter]) -> list[SetParametersResult]:
        return [self.set_parameters_atomically([p]) for p in parameter_list]

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        checked = []
        for p in parameter_list:
            setting = self.parameter_setting(p.name)
            current = self.get_parameter(p.name) if self.has_parameter(p.name) else None
            read_only = current is not None and self.describe_parameter(p.name).read_only
            if setting is None:  # rclpy's own rules, but a no-op set of a read-only one succeeds
                if not (read_only and current.value == p.value):
                    checked.append(p)
                continue
            try:
                value = coerce(setting, p)
                if read_only:
                    if value.value == current.value:
                        continue
                    raise SettingError(p.name, "is read-only", self.READ_ONLY_HINT)
            except SettingError as e:
                return SetParametersResult(successful=False, reason=str(e))
            checked.append(value)
        if not checked:
            return SetParametersResult(successful=True)
        return super().set_parameters_atomically(checked)
