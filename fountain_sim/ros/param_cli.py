"""``fountain_param``: ``ros2 param`` for installs without ros2cli (pip installs).

    fountain_param list /fountain_sim
    fountain_param get /fountain_sim emitter.rate
    fountain_param set /fountain_sim emitter.rate 300
    fountain_param describe /fountain_sim emitter.rate
    fountain_param dump /fountain_sim [--output FILE]
    fountain_param load /fountain_sim FILE

It speaks the standard rcl_interfaces parameter services of any node. ``set`` parses VALUE exactly as
``ros2 param set`` does (YAML: ``300`` is an integer, ``[4.0, 7.0]`` a double array, ``true`` a bool,
anything else a string). ``dump`` writes a ``--params-file`` YAML; ``load`` sets what such a file
gives for the node (its own section and ``/**``), with the types YAML gave the values.
Exit status: 0 done, 1 refused or not found, 2 bad usage.
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Any

import rclpy
import rclpy.executors
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient

from ..settings import suggestion
from .params import parse_yaml_value

#: ParameterType -> (ros2 param get label, ros2 param describe type name)
_LABELS = {
    ParameterType.PARAMETER_BOOL: ("Boolean value is:", "boolean"),
    ParameterType.PARAMETER_INTEGER: ("Integer value is:", "integer"),
    ParameterType.PARAMETER_DOUBLE: ("Double value is:", "double"),
    ParameterType.PARAMETER_STRING: ("String value is:", "string"),
    ParameterType.PARAMETER_BYTE_ARRAY: ("Byte values are:", "byte array"),
    ParameterType.PARAMETER_BOOL_ARRAY: ("Boolean values are:", "boolean array"),
    ParameterType.PARAMETER_INTEGER_ARRAY: ("Integer values are:", "integer array"),
    ParameterType.PARAMETER_DOUBLE_ARRAY: ("Double values are:", "double array"),
    ParameterType.PARAMETER_STRING_ARRAY: ("String values are:", "string array"),
}


class Failed(Exception):
    """A refusal or a missing node/parameter: printed, exit status 1."""


class Remote:
    """The parameter services of one remote node, called synchronously."""

    def __init__(self, node, name: str, timeout: float):
        self.node, self.name, self.timeout = node, name, timeout
        self.executor = rclpy.executors.SingleThreadedExecutor(context=node.context)
        self.executor.add_node(node)
        self.client = AsyncParameterClient(node, name)
        if not self.client.wait_for_services(timeout_sec=timeout):
            raise Failed(f"node {name} not found: its parameter services did not appear within {timeout:g} s "
                         "(is it running, with the same ROS_DOMAIN_ID?)")

    def wait(self, future):
        self.executor.spin_until_future_complete(future, timeout_sec=self.timeout)
        if not future.done():
            raise Failed(f"node {self.name} did not answer within {self.timeout:g} s")
        return future.result()

    def names(self) -> list[str]:
        return sorted(self.wait(self.client.list_parameters()).result.names)

    def values(self, names: list[str]) -> list:
        values = list(self.wait(self.client.get_parameters(names)).values)
        if len(values) != len(names):  # the service answers nothing when a name is not declared
            self.missing(names)
        for name, value in zip(names, values):
            if value.type == ParameterType.PARAMETER_NOT_SET:
                raise Failed(f"parameter {name} is not set on {self.name}")
        return values

    def missing(self, names: list[str]):
        known = self.names()
        for name in names:
            if name not in known:
                raise Failed(f"parameter {name} is not declared on {self.name}{suggestion(name, known)}")
        raise Failed(f"{self.name} gave no answer for {names}")

    def set(self, parameters: list[Parameter]) -> list:
        return list(self.wait(self.client.set_parameters(parameters)).results)


def _python(value) -> Any:
    v = parameter_value_to_python(value)
    return [x.decode() if isinstance(x, bytes) else x for x in v] if isinstance(v, list) else v


def _nested(flat: dict[str, Any]) -> dict:
    """{'emitter.rate': 1} -> {'emitter': {'rate': 1}} (the params-file layout ros2 param dump writes)."""
    out: dict = {}
    for name, value in sorted(flat.items()):
        *sections, leaf = name.split(".")
        d = out
        for s in sections:
            d = d.setdefault(s, {})
        d[leaf] = value
    return out


def _flat(tree: dict, prefix: str = "") -> dict[str, Any]:
    out = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            out.update(_flat(value, name + "."))
        else:
            out[name] = value
    return out


def _parameter(name: str, value: Any) -> Parameter:
    try:
        return Parameter(name, value=value)
    except (TypeError, ValueError):  # a mixed list: ros2 param sends it as text too
        return Parameter(name, value=str(value))


def cmd_list(remote: Remote, args) -> None:
    for name in remote.names():
        if not args.prefixes or any(name.startswith(p) for p in args.prefixes):
            print(name)


def cmd_get(remote: Remote, args) -> None:
    (value,) = remote.values([args.name])
    label = _LABELS[value.type][0]
    print(_python(value) if args.hide_type else f"{label} {_python(value)}")


def cmd_set(remote: Remote, args) -> None:
    (result,) = remote.set([Parameter(args.name, value=parse_yaml_value(args.value))])
    if not result.successful:
        raise Failed("Setting parameter failed" + (f": {result.reason}" if result.reason else ""))
    print("Set parameter successful" + (f": {result.reason}" if result.reason else ""))


def cmd_describe(remote: Remote, args) -> None:
    descriptors = remote.wait(remote.client.describe_parameters(args.names)).descriptors
    if len(descriptors) != len(args.names):
        remote.missing(args.names)
    for d in descriptors:
        lines = [f"Parameter name: {d.name}", f"  Type: {_LABELS[d.type][1]}"]
        if d.description:
            lines.append(f"  Description: {d.description}")
        constraints = []
        for r in d.floating_point_range:
            constraints += [f"Min value: {r.from_value}", f"Max value: {r.to_value}"] + \
                           ([f"Step: {r.step}"] if r.step else [])
        for r in d.integer_range:
            constraints += [f"Min value: {r.from_value}", f"Max value: {r.to_value}", f"Step: {r.step}"]
        if d.read_only:
            constraints.append("Read only: true")
        if d.additional_constraints:
            constraints.append(f"Additional constraints: {d.additional_constraints}")
        if constraints:
            lines += ["  Constraints:"] + [f"    {c}" for c in constraints]
        print("\n".join(lines))


def cmd_dump(remote: Remote, args) -> None:
    names = remote.names()
    flat = {n: _python(v) for n, v in zip(names, remote.values(names))}
    text = yaml.safe_dump({remote.name: {"ros__parameters": _nested(flat)}}, sort_keys=False)
    if args.output:
        with open(args.output, "w") as f:
            f.write(text)
    else:
        sys.stdout.write(text)


def cmd_load(remote: Remote, args) -> None:
    try:
        with open(args.file) as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as e:
        raise Failed(f"cannot read {args.file}: {e}") from None
    keys = [k for k in ("/**", remote.name, remote.name.lstrip("/")) if isinstance(data, dict) and k in data]
    if not keys:
        found = list(data) if isinstance(data, dict) else []
        raise Failed(f"{args.file} has no parameters for {remote.name} (nor /**); it has: {found}")
    flat: dict[str, Any] = {}
    for key in keys:
        section = data[key]
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise Failed(f"{args.file}: {key} must hold a ros__parameters mapping")
        flat.update(_flat(section["ros__parameters"]))
    parameters = [_parameter(name, value) for name, value in flat.items()]
    failed = 0
    for p, result in zip(parameters, remote.set(parameters)):
        if result.successful:
            print(f"Set parameter {p.name} successful")
        else:
            failed += 1
            print(f"Set parameter {p.name} failed: {result.reason}", file=sys.stderr)
    if failed:
        raise Failed(f"{failed} of {len(parameters)} parameters refused")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="fountain_param", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--timeout", type=float, default=10.0, help="seconds to wait for the node (default 10)")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("list", help="parameter names of NODE")
    p.add_argument("node")
    p.add_argument("prefixes", nargs="*", help="only names starting with one of these")
    p.set_defaults(run=cmd_list)
    p = sub.add_parser("get", help="one parameter's value")
    p.add_argument("node")
    p.add_argument("name")
    p.add_argument("--hide-type", action="store_true", help="print only the value")
    p.set_defaults(run=cmd_get)
    p = sub.add_parser("set", help="set one parameter (VALUE parsed as YAML, as ros2 param set does)")
    p.add_argument("node")
    p.add_argument("name")
    p.add_argument("value")
    p.set_defaults(run=cmd_set)
    p = sub.add_parser("describe", help="type, description, range and read-only flag")
    p.add_argument("node")
    p.add_argument("names", nargs="+")
    p.set_defaults(run=cmd_describe)
    p = sub.add_parser("dump", help="all parameters as a --params-file YAML")
    p.add_argument("node")
    p.add_argument("--output", help="write to this file instead of stdout")
    p.set_defaults(run=cmd_dump)
    p = sub.add_parser("load", help="set the parameters a --params-file YAML gives NODE")
    p.add_argument("node")
    p.add_argument("file")
    p.set_defaults(run=cmd_load)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    name = args.node if args.node.startswith("/") else "/" + args.node
    context = rclpy.Context()
    rclpy.init(args=[], context=context)
    node = rclpy.create_node(f"fountain_param_{os.getpid()}", context=context, start_parameter_services=False,
                             enable_rosout=False)
    try:
        args.run(Remote(node, name, args.timeout), args)
        return 0
    except Failed as e:
        print(f"fountain_param: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


if __name__ == "__main__":
    sys.exit(main())
