"""The fountain_sim node as a real process on loopback DDS: topics and QoS, parameters as
``ros2 param set`` sends them, services, parameter files and clean shutdown."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from fountain_msgs.msg import SimStats
from fountain_msgs.srv import LoadScene
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2, PointField
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import Marker, MarkerArray

from fountain_sim.ros import (CLOCK_TOPIC, FIRST_CLOUD_LOG, GEOMETRY_TOPIC, PARTICLE_MARKER_NS, PARTICLES_TOPIC,
                              STATS_TOPIC, pointcloud)
from fountain_sim.ros.sim_node import NODE_SETTINGS
from fountain_sim.sph import Scene, Simulation

ROOT = Path(__file__).resolve().parents[2]
NODE = "/fountain_sim"
#: A small scene without an emitter (its parameters differ from jet's), as inline YAML.
TANK = """
name: tiny_tank
domain: {min: [-0.05, -0.05, -0.05], max: [0.25, 0.25, 0.4]}
fluid: {spacing: 0.025}
solver: wcsph
effects: [gravity]
particles: {max_count: 2000}
boundaries: [{type: box, min: [0, 0, 0], max: [0.2, 0.2, 0.3]}]
fluid_blocks: [{type: box, min: [0, 0, 0], max: [0.2, 0.2, 0.1]}]
"""
RELIABLE = QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def t(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


@pytest.fixture
def start_sim(spawn):
    def _start(*ros_args: str, wait: bool = True):
        exe = str(Path(sys.executable).parent / "fountain_sim")
        proc = spawn([exe, "--ros-args", *ros_args], name="fountain_sim")
        if wait:
            assert proc.wait_for_log(FIRST_CLOUD_LOG, timeout=300), proc.log()
        return proc
    return _start


def test_topics_match_reliable_and_best_effort_readers_and_geometry_is_latched(start_sim, ros):
    proc = start_sim()  # the default scene: fountain
    reliable = ros.collect(PointCloud2, PARTICLES_TOPIC, RELIABLE)
    best_effort = ros.collect(PointCloud2, PARTICLES_TOPIC, qos_profile_sensor_data)
    stats = ros.collect(SimStats, STATS_TOPIC, RELIABLE)
    clock = ros.collect(Clock, CLOCK_TOPIC, QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))
    geometry = ros.collect(MarkerArray, GEOMETRY_TOPIC, LATCHED)  # joins after it was published
    assert ros.spin_until(lambda: len(reliable) >= 3 and len(best_effort) >= 3 and len(stats) >= 2
                          and clock and geometry, timeout=60), proc.log()

    cloud = reliable[-1]
    assert [f.name for f in cloud.fields] == list(pointcloud.FIELDS)
    assert {f.datatype for f in cloud.fields} == {PointField.FLOAT32}
    assert cloud.header.frame_id == "fountain" and cloud.is_dense and not cloud.is_bigendian
    points = pointcloud.decode(cloud)
    assert len(points) == cloud.width > 1000  # the fountain's basin starts full of water
    xyz = pointcloud.xyz(points)
    lo, hi = Scene.load("fountain").values["domain.min"], Scene.load("fountain").values["domain.max"]
    assert ((xyz >= np.float32(lo)) & (xyz <= np.float32(hi))).all()  # inside the domain
    assert 900 < float(np.median(points["density"])) < 1100  # resting basin water, SI
    stamps = [t(c.header.stamp) for c in reliable]
    assert stamps == sorted(stamps) and stamps[-1] > stamps[0]

    s = stats[-1]
    scene = Scene.load("fountain")
    capacity = scene.values["particles.max_count"]
    assert s.solver == scene.solver and list(s.effects) == scene.effects
    assert s.particles_capacity == capacity and 0 < s.particles_alive <= capacity and s.step > 0
    assert s.header.frame_id == "fountain" and len(s.stage_names) == len(s.stage_times) > 0
    assert s.real_time_factor > 0.0

    markers = {m.ns: m for m in geometry[0].markers if m.action == Marker.ADD}
    assert geometry[0].markers[0].action == Marker.DELETEALL
    assert {"domain", "basin", "nozzle", PARTICLE_MARKER_NS} <= set(markers)
    basin = next(b for b in scene.boundaries if b["type"] == "basin")
    nozzle = next(b for b in scene.boundaries if b["type"] == "nozzle")
    assert markers["basin"].type == Marker.CYLINDER and markers["basin"].scale.x == pytest.approx(2 * basin["radius"])
    assert markers["basin"].pose.position.z == pytest.approx(basin["center"][2] + basin["height"] / 2)
    assert markers["nozzle"].pose.position.z == pytest.approx(nozzle["position"][2] - nozzle["height"] / 2)
    assert len(markers["domain"].points) == 24
    assert markers[PARTICLE_MARKER_NS].scale.x == pytest.approx(scene.values["fluid.spacing"])  # the diameter
    assert t(clock[-1].clock) > 0.0

    assert ros.set_param(NODE, "frame_id", "world").successful  # clouds and geometry move with it
    assert ros.spin_until(lambda: reliable[-1].header.frame_id == "world" and len(geometry) >= 2, timeout=30)
    assert {m.header.frame_id for m in geometry[-1].markers} == {"world"}


def _widths(clouds, lo, hi):
    return [(t(c.header.stamp), c.width) for c in clouds if lo <= t(c.header.stamp) <= hi]


def _slope(samples):
    (t0, n0), (t1, n1) = samples[0], samples[-1]
    return (n1 - n0) / (t1 - t0)


def test_parameters_set_as_ros2_param_does(start_sim, ros):
    proc = start_sim("-p", "scene:=jet", "-p", "paused:=true", "-p", "emitter.rate:=100")
    names = ros.list_params(NODE)
    for key in ("emitter.rate", "emitter.speeds", "gravity", "particles.max_count", *NODE_SETTINGS.keys()):
        assert key in names
    rate, spacing = ros.describe(NODE, ["emitter.rate", "fluid.spacing"])
    assert rate.floating_point_range[0].from_value == 0.0 and not rate.read_only
    assert spacing.read_only and "fixed when the scene loads" in spacing.description

    clouds = ros.collect(PointCloud2, PARTICLES_TOPIC, RELIABLE)
    assert ros.set_param(NODE, "paused", "false").successful
    assert ros.spin_until(lambda: clouds and t(clouds[-1].header.stamp) >= 0.9, timeout=120), proc.log()
    # YAML integer for a double parameter (the jet's nozzle clearance allows up to 500 particles/s)
    result = ros.set_param(NODE, "emitter.rate", "450")
    assert result.successful, result.reason
    changed_at = t(clouds[-1].header.stamp)
    value = ros.get_param(NODE, "emitter.rate")
    assert value == 450.0 and isinstance(value, float)

    refused = ros.set_param(NODE, "emitter.rate", "2000000.0")
    assert not refused.successful
    assert refused.reason == "emitter.rate: 2e+06 is out of range (allowed: a number in [0, 1e+06] 1/s)"
    assert not ros.set_param(NODE, "emitter.rate", "lots").successful
    assert ros.get_param(NODE, "emitter.rate") == 450.0
    read_only = ros.set_param(NODE, "fluid.spacing", "0.05")
    assert not read_only.successful and read_only.reason.startswith("fluid.spacing: is read-only")
    assert ros.get_param(NODE, "fluid.spacing") == 0.02

    assert ros.spin_until(lambda: t(clouds[-1].header.stamp) >= changed_at + 1.0, timeout=120), proc.log()
    before = _slope(_widths(clouds, 0.2, 0.85))  # none expire before the jet's 3 s lifetime
    after = _slope(_widths(clouds, changed_at + 0.2, changed_at + 1.0))
    assert before == pytest.approx(100, rel=0.25)
    assert after > 3.0 * before, (before, after)
    assert proc.alive()


def test_the_solver_is_chosen_at_launch_and_fixed_while_the_scene_runs(start_sim, ros):
    """-p solver:=dfsph runs the fountain with DFSPH: WCSPH's own settings (the scene's stiffness) go, the
    others stay, and the parameter is read-only from then on; a scene load shows that scene's solver."""
    proc = start_sim("-p", "solver:=dfsph", "-p", "emitter.rate:=120")
    stats = ros.collect(SimStats, STATS_TOPIC, RELIABLE)
    assert ros.spin_until(lambda: stats and stats[-1].solver == "dfsph", timeout=60), proc.log()
    assert stats[-1].solver_iterations >= 2  # DFSPH's constant-density solve runs at least 2
    names = ros.list_params(NODE)
    assert "solver" in names and "dfsph.density_tolerance" in names and "fluid.stiffness" not in names
    assert ros.get_param(NODE, "solver") == "dfsph" and ros.get_param(NODE, "emitter.rate") == 120.0
    (solver,) = ros.describe(NODE, ["solver"])
    assert solver.read_only and "wcsph" in solver.additional_constraints
    refused = ros.set_param(NODE, "solver", "wcsph")
    assert not refused.successful and refused.reason.startswith("solver: is read-only"), refused.reason
    assert ros.get_param(NODE, "solver") == "dfsph" and proc.alive()
    loaded = ros.call(LoadScene, f"{NODE}/load_scene", LoadScene.Request(name="jet"))
    assert loaded.success, loaded.message
    assert ros.get_param(NODE, "solver") == "none" and "dfsph.density_tolerance" not in ros.list_params(NODE)
    proc.signal(signal.SIGTERM)
    assert proc.popen.wait(timeout=30) == 0, proc.log()

    proc = start_sim("-p", "solver:=sph", wait=False)
    assert proc.popen.wait(timeout=120) == 2
    assert "solver: unknown value 'sph'; did you mean 'wcsph'? (allowed: wcsph | dfsph | none)" in proc.log()


def test_services_pause_reset_and_scene_loading(start_sim, ros, tmp_path):
    proc = start_sim("-p", "scene:=jet")
    stats = ros.collect(SimStats, STATS_TOPIC, RELIABLE)
    assert ros.spin_until(lambda: stats and t(stats[-1].header.stamp) > 0.3, timeout=60), proc.log()

    assert ros.call(SetBool, f"{NODE}/pause", SetBool.Request(data=True)).success
    assert ros.get_param(NODE, "paused") is True
    ros.spin_for(0.5)
    held = t(stats[-1].header.stamp)
    ros.spin_for(1.0)
    assert t(stats[-1].header.stamp) == held and stats[-1].real_time_factor == 0.0
    assert ros.call(SetBool, f"{NODE}/pause", SetBool.Request(data=False)).success
    assert ros.spin_until(lambda: t(stats[-1].header.stamp) > held + 0.2, timeout=60)

    assert ros.set_param(NODE, "emitter.rate", "900").successful
    reply = ros.call(Trigger, f"{NODE}/reset", Trigger.Request())
    assert reply.success, reply.message
    count = len(stats)
    assert ros.spin_until(lambda: len(stats) > count + 1, timeout=30)
    assert t(stats[-1].header.stamp) < held  # back near t = 0
    assert ros.get_param(NODE, "emitter.rate") == 900.0  # live values survive a reset

    broken = ros.call(LoadScene, f"{NODE}/load_scene", LoadScene.Request(yaml=TANK.replace("0.025", "-1")))
    assert not broken.success and broken.message.startswith("fluid.spacing: -1 is out of range (allowed:")
    missing = ros.call(LoadScene, f"{NODE}/load_scene", LoadScene.Request(name="fontain"))
    assert not missing.success and "did you mean 'fountain'" in missing.message
    both = ros.call(LoadScene, f"{NODE}/load_scene", LoadScene.Request(name="jet", path="/x.yaml"))
    assert not both.success and "exactly one of name, path, yaml" in both.message
    refused = ros.set_param(NODE, "scene", "no_such_scene")
    assert not refused.successful and refused.reason.startswith("scene: no built-in scene or file named")
    assert ros.get_param(NODE, "scene") == "jet"
    now = t(stats[-1].header.stamp)  # ... and the jet runs on
    assert ros.spin_until(lambda: t(stats[-1].header.stamp) > now + 0.2, timeout=60)
    assert stats[-1].solver == "none"

    path = tmp_path / "tank.yaml"
    path.write_text(TANK)
    loaded = ros.call(LoadScene, f"{NODE}/load_scene", LoadScene.Request(path=str(path)), timeout=120)
    assert loaded.success, loaded.message
    names = ros.list_params(NODE)
    assert "emitter.rate" not in names and "fluid.stiffness" in names
    assert ros.get_param(NODE, "scene") == str(path)
    assert ros.get_param(NODE, "particles.max_count") == 2000
    assert ros.get_param(NODE, "fluid.spacing") == 0.025  # a read-only value follows the scene too
    assert ros.spin_until(lambda: stats[-1].solver == "wcsph" and stats[-1].particles_capacity == 2000, 60)

    back = ros.set_param(NODE, "scene", "jet")  # the parameter loads a scene too
    assert back.successful, back.reason
    assert "emitter.rate" in ros.list_params(NODE)
    assert ros.get_param(NODE, "emitter.rate") == 400.0  # the scene's own value
    assert ros.spin_until(lambda: stats[-1].solver == "none", timeout=60)
    assert proc.alive()


def test_a_guard_pause_is_reported_in_stats_and_reset_goes_on(start_sim, ros, tmp_path):
    """200 particles emitted at one point with the no-overlap rule off: the step guard cannot make a
    step pass, pauses the engine, and SimStats says so and why; the node stays up and answers, and with
    the rule back on a reset runs the scene again."""
    data = Scene.load("fountain").with_overrides({
        "fluid.spacing": 0.05, "emitter.speeds": [0.0], "emitter.spread": 0.0, "emitter.jitter": 0.0,
        "emitter.rate": 1e6, "emitter.clearance": 0.0, "emitter.position": [0.15, 0.15, 0.6]}).to_dict()
    data["name"] = "coincident_burst"
    data["particles"]["max_count"] = Simulation(Scene.from_dict(data)).initial_count + 200
    path = tmp_path / "burst.yaml"
    path.write_text(yaml.safe_dump(data))
    proc = start_sim("-p", f"scene:={path}")
    stats = ros.collect(SimStats, STATS_TOPIC, RELIABLE)
    assert ros.spin_until(lambda: stats and stats[-1].guard_paused, timeout=120), proc.log()
    reason = stats[-1].paused_reason
    assert ("density error" in reason or "speed" in reason) and stats[-1].rollbacks >= 1, reason
    assert proc.wait_for_log("call ~/reset or ~/load_scene to go on", timeout=10), proc.log()
    assert np.isfinite(stats[-1].max_speed) and stats[-1].real_time_factor == 0.0
    assert ros.get_param(NODE, "paused") is False  # the guard's pause is not the user's
    assert ros.set_param(NODE, "emitter.clearance", "0.5").successful
    assert ros.call(Trigger, f"{NODE}/reset", Trigger.Request()).success
    count = len(stats)
    assert ros.spin_until(lambda: len(stats) > count + 3 and t(stats[-1].header.stamp) > 0.2, timeout=60)
    assert not stats[-1].guard_paused and stats[-1].paused_reason == "", stats[-1].paused_reason
    assert proc.alive()


def test_the_real_time_params_file(start_sim, ros):
    """``fountain_sim/config/fountain_realtime.yaml``, the README's real-time fountain: DFSPH at CFL 0.8
    with closing speeds, and it runs (the clouds' real-time factor is the benchmark's, not a test's)."""
    proc = start_sim("--params-file", str(ROOT / "fountain_sim/config/fountain_realtime.yaml"))
    assert ros.get_param(NODE, "solver") == "dfsph"
    assert ros.get_param(NODE, "time.cfl") == 0.8
    assert ros.get_param(NODE, "time.dt_max") == 0.004
    assert ros.get_param(NODE, "time.step_speed") == "closing"
    assert ros.get_param(NODE, "threads") == 2
    stats = ros.collect(SimStats, STATS_TOPIC, RELIABLE)
    assert ros.spin_until(lambda: stats and stats[-1].solver == "dfsph" and stats[-1].step > 50, timeout=60), \
        proc.log()
    assert not stats[-1].guard_paused and stats[-1].rollbacks == 0
    assert proc.stop() == 0


def test_params_file_and_clean_stop(start_sim, ros, tmp_path):
    example = ROOT / "fountain_sim/config/fountain_sim.yaml"
    proc = start_sim("--params-file", str(example), "-p", "scene:=fountain", "-p", "emitter.rate:=250")
    assert ros.get_param(NODE, "emitter.rate") == 250.0  # -p wins over the file, and an int is fine
    assert ros.get_param(NODE, "emitter.speeds") == [4.0, 7.0]
    assert ros.get_param(NODE, "particles.lifetime") == 4.0
    assert ros.get_param(NODE, "stats_rate") == 5.0
    assert proc.stop() == 0  # SIGINT
    assert "Traceback" not in proc.log_path.read_text()

    bad = tmp_path / "bad.yaml"
    bad.write_text("fountain_sim:\n  ros__parameters:\n    scene: jet\n    emitter:\n      rate: -3\n")
    proc = start_sim("--params-file", str(bad), wait=False)
    assert proc.popen.wait(timeout=120) == 2
    assert "emitter.rate: -3 is out of range (allowed: a number in [0, " in proc.log()

    proc = start_sim("-p", "particles.max_count:=10", wait=False)  # valid alone, but the basin holds more
    assert proc.popen.wait(timeout=120) == 2
    assert "cannot start scene 'fountain': particles.max_count: the initial fluid has" in proc.log()

    proc = start_sim("-p", "scene:=jet", "-p", "emitter.rat:=5")
    assert "emitter.rat: set in the parameters, but not a parameter of this node or of scene 'jet'; " \
           "did you mean 'emitter.rate'?; ignored" in proc.log()
    proc.signal(signal.SIGTERM)
    assert proc.popen.wait(timeout=30) == 0, proc.log()


def test_calls_are_answered_while_the_simulation_steps_flat_out(start_sim, ros):
    """real_time_factor far above what the machine can do: the node steps without pause, and parameter
    and service calls are still answered (the latency is printed, not asserted)."""
    proc = start_sim("-p", "real_time_factor:=1000.0")  # the fountain: thousands of particles, WCSPH
    stats = ros.collect(SimStats, STATS_TOPIC, RELIABLE)
    assert ros.spin_until(lambda: len(stats) >= 3, timeout=60), proc.log()
    assert 0.0 < stats[-1].real_time_factor < 1000.0  # behind: it never waits between steps
    latencies = []
    for i in range(10):
        start = time.monotonic()
        assert ros.get_param(NODE, "emitter.rate") == (300.0 if i == 0 else 300.0 + i)  # the last set
        assert ros.set_param(NODE, "emitter.rate", str(301 + i)).successful
        latencies.append(time.monotonic() - start)
    start = time.monotonic()
    assert ros.call(SetBool, f"{NODE}/pause", SetBool.Request(data=True)).success
    latencies.append(time.monotonic() - start)
    print(f"get+set round trips while stepping flat out: max {max(latencies) * 1e3:.0f} ms, "
          f"median {sorted(latencies)[len(latencies) // 2] * 1e3:.0f} ms")
    assert proc.alive()


def test_the_simulation_survives_its_viewer_dying(start_sim, spawn, ros, tmp_path):
    """The bridge is SIGKILLed: the node goes on simulating, publishing stats and answering.
    (Whether its clouds keep reaching other readers is Fast DDS's part; see test_bridge.py.)"""
    proc = start_sim("-p", "scene:=jet")
    stats = ros.collect(SimStats, STATS_TOPIC, RELIABLE)
    bridge = spawn([str(Path(sys.executable).parent / "fountain_bridge"), "--ros-args", "-p",
                    f"rerun:=save:{tmp_path / 'b.rrd'}"], name="fountain_bridge")
    assert bridge.wait_for_log("receiving clouds on", timeout=120), bridge.log()
    assert ros.spin_until(lambda: len(stats) >= 2, timeout=60), proc.log()
    bridge.signal(signal.SIGKILL)
    bridge.popen.wait(timeout=30)
    seen = t(stats[-1].header.stamp)
    assert ros.spin_until(lambda: t(stats[-1].header.stamp) > seen + 0.5, timeout=60), proc.log()
    assert ros.set_param(NODE, "emitter.rate", "200").successful and proc.alive()


def test_help_lists_the_node_parameters_and_stray_arguments_are_refused():
    exe = str(Path(sys.executable).parent / "fountain_sim")
    shown = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=60)
    assert shown.returncode == 0
    for s in NODE_SETTINGS:
        assert f"  {s.key} " in shown.stdout
    stray = subprocess.run([exe, "--scene", "jet"], capture_output=True, text=True, timeout=60)
    assert stray.returncode == 2 and stray.stderr.startswith("usage: fountain_sim [--ros-args")
