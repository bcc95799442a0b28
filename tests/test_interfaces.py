"""fountain_msgs over a real ROS graph: a SimStats message and a LoadScene call round-trip between
this test process and a peer process (tests/helpers/interface_echo.py), on loopback DDS."""
import os
import time

import pytest
import rclpy
from rclpy.node import Node

from fountain_msgs.msg import SimStats
from fountain_msgs.srv import LoadScene


@pytest.fixture
def peer(spawn, python, root):
    proc = spawn([python, str(root / "tests/helpers/interface_echo.py")], name="interface_echo")
    assert proc.wait_for_log("interface_echo ready", timeout=60), proc.log()
    return proc


@pytest.fixture
def node():
    context = rclpy.Context()
    rclpy.init(context=context)
    n = Node("interface_test", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(n)
    yield n, executor
    n.destroy_node()
    rclpy.shutdown(context=context)


def spin_until(executor, done, timeout):
    deadline = time.monotonic() + timeout
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)
    return done()


def test_discovery_is_local_and_domain_is_ours():
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert 1 <= int(os.environ["ROS_DOMAIN_ID"]) <= 100


def test_simstats_round_trip(peer, node):
    n, executor = node
    received = []
    n.create_subscription(SimStats, "stats_out", received.append, 10)
    pub = n.create_publisher(SimStats, "stats_in", 10)
    msg = SimStats()
    msg.header.stamp.sec, msg.header.stamp.nanosec, msg.header.frame_id = 3, 500_000_000, "fountain"
    msg.step, msg.dt, msg.particles_alive, msg.particles_capacity = 41, 1e-3, 1234, 20000
    msg.density_error_mean, msg.max_speed, msg.solver, msg.solver_iterations = 0.004, 7.25, "wcsph", 1
    msg.effects = ["gravity", "pressure", "viscosity"]
    msg.stage_names, msg.stage_times = ["grid", "density"], [0.001, 0.002]

    def keep_publishing():
        if not received:
            pub.publish(msg)
        return bool(received)

    assert spin_until(executor, keep_publishing, timeout=30), "no SimStats came back from the peer process"
    echo = received[0]
    assert echo.step == 42
    assert (echo.header.stamp.sec, echo.header.stamp.nanosec, echo.header.frame_id) == (3, 500_000_000, "fountain")
    assert echo.particles_alive == 1234 and echo.particles_capacity == 20000
    assert echo.solver == "wcsph" and list(echo.effects) == ["gravity", "pressure", "viscosity"]
    assert list(echo.stage_names) == ["grid", "density"] and list(echo.stage_times) == [0.001, 0.002]


def test_load_scene_round_trip(peer, node):
    n, executor = node
    client = n.create_client(LoadScene, "load_scene")
    assert spin_until(executor, client.service_is_ready, timeout=30), "LoadScene service never appeared"

    def call(**fields):
        future = client.call_async(LoadScene.Request(**fields))
        assert spin_until(executor, future.done, timeout=15)
        return future.result()

    ok = call(name="fountain")
    assert ok.success and "fountain" in ok.message
    refused = call(name="fontain")
    assert not refused.success and refused.message.startswith("name:") and "allowed" in refused.message
