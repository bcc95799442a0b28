"""Shared helpers for the ROS tests: a real rclpy node in the test process (``ros``) that subscribes,
calls services and sets parameters the way ``ros2 param set`` does, on the session's DDS domain;
and for the bridge tests: ``start_bridge``, ``start_publisher`` (a synthetic fountain, no engine),
``rerun_env`` (Rerun with analytics off), ``free_port`` and ``listening``."""
from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any, Callable

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile

from fountain_sim.ros.params import parse_yaml_value


class RosClient:
    """One test-side node with a single-threaded executor; everything waits by spinning it."""

    def __init__(self):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = Node("fountain_test_client", context=self.context)
        self.executor = rclpy.executors.SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def close(self):
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    def spin_until(self, done: Callable[[], Any], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return bool(done())

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def collect(self, msg_type, topic: str, qos: QoSProfile | int = 10) -> list:
        """Subscribe; received messages are appended to the returned list."""
        received: list = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def call(self, srv_type, name: str, request, timeout: float = 30.0):
        client = self.node.create_client(srv_type, name)
        assert self.spin_until(client.service_is_ready, timeout), f"service {name} never appeared"
        future = client.call_async(request)
        assert self.spin_until(future.done, timeout), f"service {name} did not answer within {timeout} s"
        return future.result()

    def params(self, node_name: str, timeout: float = 30.0) -> AsyncParameterClient:
        client = AsyncParameterClient(self.node, node_name)
        assert client.wait_for_services(timeout_sec=timeout), f"no parameter services for {node_name}"
        return client

    def _wait(self, future, timeout: float = 30.0):
        assert self.spin_until(future.done, timeout), "parameter service did not answer"
        return future.result()

    def set_param(self, node_name: str, name: str, text: str):
        """``ros2 param set NODE NAME TEXT``: the value parsed as YAML; returns SetParametersResult."""
        value = parse_yaml_value(text)
        response = self._wait(self.params(node_name).set_parameters([Parameter(name, value=value)]))
        return response.results[0]

    def get_param(self, node_name: str, name: str) -> Any:
        response = self._wait(self.params(node_name).get_parameters([name]))
        return rclpy.parameter.parameter_value_to_python(response.values[0])

    def list_params(self, node_name: str) -> list[str]:
        return list(self._wait(self.params(node_name).list_parameters()).result.names)

    def describe(self, node_name: str, names: list[str]) -> list:
        return list(self._wait(self.params(node_name).describe_parameters(names)).descriptors)


@pytest.fixture
def ros():
    client = RosClient()
    yield client
    client.close()


# ---------------------------------------------------------------------------------------------- bridge
def free_port() -> int:
    """A TCP port nothing listens on now, on 127.0.0.1."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def listening(port: int) -> bool:
    """Whether something accepts TCP connections on 127.0.0.1:port."""
    import socket

    try:
        with socket.create_connection(("127.0.0.1", port), timeout=0.5):
            return True
    except OSError:
        return False


@pytest.fixture(scope="session")
def rerun_env(tmp_path_factory) -> dict[str, str]:
    """Environment for processes that run Rerun: a config home of their own with Rerun's usage
    analytics off, so no test ever sends anything off this machine (whatever the user configured)."""
    import shutil
    import subprocess

    home = tmp_path_factory.mktemp("rerun_config")
    env = {"XDG_CONFIG_HOME": str(home / "config"), "XDG_DATA_HOME": str(home / "data")}
    subprocess.run([shutil.which("rerun"), "analytics", "disable"], env={**os.environ, **env},
                   stdin=subprocess.DEVNULL, capture_output=True, check=True, timeout=60)
    return env


@pytest.fixture
def start_bridge(spawn, rerun_env):
    """``start_bridge(*ros_args) -> Process``: fountain_bridge, started and subscribed."""
    def _start(*ros_args: str, wait: bool = True):
        exe = str(Path(sys.executable).parent / "fountain_bridge")
        proc = spawn([exe, "--ros-args", *ros_args], name="bridge", env=rerun_env)
        if wait:
            assert proc.wait_for_log("waiting for clouds", timeout=60), proc.log()
        return proc
    return _start


@pytest.fixture
def start_publisher(spawn):
    """``start_publisher(particles, seconds=0, start_time=0, rate=30) -> Process``: the synthetic fountain
    (``fountain_bench pipeline publish``: no engine) on the simulation node's topics."""
    def _start(particles: int, seconds: float = 0.0, start_time: float = 0.0, wait_subscriber: bool = False,
               rate: float = 30.0):
        argv = [sys.executable, "-m", "fountain_sim.bench.pipeline", "publish", "--particles", str(particles),
                "--seconds", str(seconds), "--start-time", str(start_time), "--rate", str(rate)]
        return spawn(argv + (["--wait-subscriber"] if wait_subscriber else []), name="publisher")
    return _start
