"""fountain_bridge as a real process on loopback DDS, recording real .rrd files.

The clouds come from the synthetic fountain (``fountain_bench pipeline publish``, no engine), so
what the recording must hold is known exactly; one test runs the real simulation node.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pyarrow as pa
import pytest
from rerun.chunk import RrdReader
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import UInt64

from fountain_sim.bench.pipeline import PARTICLE_RADIUS_M, synthetic_fountain
from fountain_sim.ros import FIRST_CLOUD_LOG, PARTICLES_TOPIC
from fountain_sim.ros.bridge_node import COLORMAP, SINK_FORMS

from .conftest import free_port, listening

BRIDGE = "/fountain_bridge"


def recording(path: Path) -> dict[str, list]:
    """Entity path -> list of (is_static, timeline names, record batch) of every chunk in the .rrd."""
    out = defaultdict(list)
    for chunk in RrdReader(str(path)).stream():
        out[chunk.entity_path].append((chunk.is_static, set(chunk.timeline_names), chunk.to_record_batch()))
    return out


def column(chunks: list, name: str) -> list:
    """All rows of one column over the chunks that have it (as Python lists)."""
    rows = []
    for _, _, batch in chunks:
        if name in batch.schema.names:
            rows += batch.column(name).to_pylist()
    return rows


def final_counts(log: str) -> tuple[int, int, int]:
    """The bridge's last line: (received, logged, dropped). Pass ``proc.log_path.read_text()`` once
    the process is stopped."""
    m = re.search(r"stopping: clouds received (\d+), logged (\d+), dropped (\d+)", log)
    assert m, log
    return tuple(int(x) for x in m.groups())


def wait_for_match(proc, pattern: str, timeout: float = 60.0, count: int = 1) -> bool:
    """Wait until the process log matches the regular expression ``pattern`` ``count`` times."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.alive():
        if len(re.findall(pattern, proc.log())) >= count:
            return True
        time.sleep(0.2)
    return len(re.findall(pattern, proc.log())) >= count


def published(proc) -> int:
    m = re.search(r"published (\d+) clouds", proc.log())
    assert m, proc.log()
    return int(m.group(1))


def rgb_of(packed: list[int]) -> np.ndarray:
    """Rerun's packed 0xRRGGBBAA colours -> (N, 3) uint8."""
    c = np.asarray(packed, dtype=np.uint32)
    return np.stack([(c >> 24) & 255, (c >> 16) & 255, (c >> 8) & 255], axis=1).astype(np.uint8)


def test_records_particles_stats_geometry_and_trails(start_bridge, start_publisher, tmp_path):
    rrd = tmp_path / "fountain.rrd"
    n = 3000
    bridge = start_bridge("-p", f"rerun:=save:{rrd}", "-p", "trails:=true", "-p", "trails.length:=5",
                          "-p", "trails.count:=100")
    pub = start_publisher(n, seconds=3.0, wait_subscriber=True)
    assert pub.popen.wait(timeout=120) == 0, pub.log()
    sent = published(pub)
    assert bridge.wait_for_log("no cloud for", timeout=30), bridge.log()  # all delivered ones are logged
    assert bridge.stop() == 0, bridge.log()
    received, logged, dropped = final_counts(bridge.log_path.read_text())
    assert 0 < received <= sent and logged + dropped == received and logged > 0

    rec = recording(rrd)
    particles = rec["/fountain/particles"]
    assert all(not static and {"sim_time", "step"} <= timelines for static, timelines, _ in particles)
    positions = column(particles, "Points3D:positions")
    assert len(positions) == logged and all(len(p) == n for p in positions)

    # The last cloud is exactly the synthetic fountain at its stamp, coloured by speed through the map.
    t = 1e-9 * particles[-1][2].column("sim_time").cast(pa.int64()).to_pylist()[-1]
    expect_pos, expect_vel, *_ = synthetic_fountain(n, t)
    np.testing.assert_allclose(np.asarray(positions[-1], dtype=np.float32), expect_pos, atol=1e-5)
    colors = rgb_of(column(particles, "Points3D:colors")[-1])
    index = {tuple(c): i for i, c in reversed(list(enumerate(COLORMAP)))}
    assert all(tuple(c) in index for c in colors)
    level = np.array([index[tuple(c)] for c in colors])
    order = np.argsort(np.linalg.norm(expect_vel, axis=1), kind="stable")
    assert (np.diff(level[order]) >= 0).all()  # faster is never lower on the map
    assert level.max() - level.min() > 128  # and the range spreads over the map
    assert column(particles, "Points3D:radii")[-1] == [pytest.approx(PARTICLE_RADIUS_M)]  # from the marker

    trails = column(rec["/fountain/trails"], "LineStrips3D:strips")
    assert len(trails) == logged and all(len(strip) == 5 for strip in trails[-1]) and len(trails[-1]) >= 100

    alive = column(rec["/stats/particles/alive"], "Scalars:scalars")
    assert alive and all(v == [n] for v in alive)
    assert {"sim_time", "step"} <= rec["/stats/particles/alive"][0][1]
    assert column(rec["/stats/timing/stage/publish"], "Scalars:scalars")

    basin, = rec["/fountain/geometry/basin/1"]
    assert basin[0] and "Cylinders3D:lengths" in basin[2].schema.names  # static
    domain, = rec["/fountain/geometry/domain/0"]
    assert domain[0] and len(column([domain], "LineStrips3D:strips")[0]) == 12  # the box's edges
    assert not any(path.startswith("/fountain/geometry/particle") for path in rec)  # a size, not a shape


def test_keeps_running_when_the_publisher_stops_and_restarts(start_bridge, start_publisher, ros, tmp_path):
    rrd = tmp_path / "restart.rrd"
    bridge = start_bridge("-p", f"rerun:=save:{rrd}", "-p", "report_period:=1.0")
    dropped_topic = ros.collect(UInt64, f"{BRIDGE}/dropped_frames")
    first = start_publisher(1000)
    assert bridge.wait_for_log("receiving clouds", timeout=60), bridge.log()
    ros.spin_for(1.5)
    first.signal(signal.SIGKILL)  # the simulation dies without a word
    assert bridge.wait_for_log("no cloud for", timeout=30), bridge.log()
    assert bridge.alive()

    # a restart: simulation time starts over. It waits for the bridge's subscription: under load its first
    # cloud reached the bridge 1.9 s after the launch once, and a publisher that did not wait had sent its
    # time past the first one's by then (a fresh-clone CI run, fourteenth session)
    second = start_publisher(2000, start_time=0.0, wait_subscriber=True)
    assert bridge.wait_for_log("went back", timeout=60), bridge.log()
    assert bridge.log().count("receiving clouds") == 2
    assert ros.spin_until(lambda: dropped_topic, timeout=10), bridge.log()
    ros.spin_for(1.0)
    assert second.stop() == 0
    assert bridge.stop() == 0, bridge.log()
    _, logged, _ = final_counts(bridge.log_path.read_text())

    sizes = [len(p) for p in column(recording(rrd)["/fountain/particles"], "Points3D:positions")]
    assert len(sizes) == logged and {1000, 2000} <= set(sizes)


def test_parameters_are_validated_like_ros2_param_set(start_bridge, ros, tmp_path):
    start_bridge("-p", f"rerun:=save:{tmp_path / 'p.rrd'}")
    bad = ros.set_param(BRIDGE, "color_by", "velocity")
    assert not bad.successful and "speed | density | pressure | age" in bad.reason
    assert ros.get_param(BRIDGE, "color_by") == "speed"
    assert ros.set_param(BRIDGE, "color_by", "density").successful
    assert ros.get_param(BRIDGE, "color_by") == "density"

    assert ros.set_param(BRIDGE, "point_radius", "0").successful  # YAML int for a double
    assert ros.get_param(BRIDGE, "point_radius") == 0.0
    too_big = ros.set_param(BRIDGE, "point_radius", "5")
    assert not too_big.successful and "point_radius" in too_big.reason and "[0, 1]" in too_big.reason
    assert ros.set_param(BRIDGE, "trails.gravity", "[0, 0, -3]").successful
    assert ros.get_param(BRIDGE, "trails.gravity") == [0.0, 0.0, -3.0]

    fixed = ros.set_param(BRIDGE, "rerun", "serve")
    assert not fixed.successful and "read-only" in fixed.reason
    d, = ros.describe(BRIDGE, ["color_by"])
    assert d.description and "speed | density" in d.additional_constraints


@pytest.mark.parametrize("sink", ["nowhere", "save:/no/such/folder/x.rrd", "connect:http://127.0.0.1:1"])
def test_a_bad_sink_is_refused_with_the_allowed_forms(start_bridge, sink):
    bridge = start_bridge("-p", f"rerun:={sink}", wait=False)
    assert bridge.popen.wait(timeout=60) == 2
    assert "rerun:" in bridge.log() and SINK_FORMS in bridge.log()


def test_connect_sink_says_no_viewer_and_retries_until_one_appears(start_bridge, start_publisher, spawn,
                                                                   rerun_env, tmp_path):
    port = free_port()
    url = f"rerun+http://127.0.0.1:{port}/proxy"
    bridge = start_bridge("-p", f"rerun:=connect:{url}", "-p", "report_period:=1.0")
    pub = start_publisher(1500)
    assert bridge.wait_for_log("no Rerun viewer reachable", timeout=30), bridge.log()
    assert wait_for_match(bridge, r"dropped [1-9]"), bridge.log()  # clouds come, nowhere to go

    saved = tmp_path / "viewer.rrd"  # a headless viewer: the rerun server saving what it receives
    viewer = spawn([shutil.which("rerun"), "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)],
                   name="viewer", env=rerun_env)
    assert bridge.wait_for_log("connected to the Rerun viewer", timeout=60), bridge.log() + viewer.log()
    assert wait_for_match(bridge, r"logged [1-9]"), bridge.log()
    assert pub.stop() == 0
    assert bridge.stop() == 0, bridge.log()
    code = viewer.stop()
    assert code in (0, 130), viewer.log_path.read_text()  # 130: rerun says it was interrupted
    _, logged, dropped = final_counts(bridge.log_path.read_text())
    assert logged > 0 and dropped > 0  # dropped while no viewer was there

    rec = recording(saved)
    assert len(column(rec["/fountain/particles"], "Points3D:positions")) > 0
    assert rec["/fountain/geometry/basin/1"][0][0]  # the geometry came after connecting, static


@pytest.fixture
def start_sim(spawn):
    """The real fountain_sim node (engine and all), default scene, first cloud out."""
    def _start():
        sim = spawn([str(Path(sys.executable).parent / "fountain_sim")], name="fountain_sim")
        assert sim.wait_for_log(FIRST_CLOUD_LOG, timeout=300), sim.log()
        return sim
    return _start


def test_bridge_survives_the_real_simulation_being_killed_and_restarted(start_sim, start_bridge, tmp_path):
    sim = start_sim()
    rrd = tmp_path / "kept.rrd"
    bridge = start_bridge("-p", f"rerun:=save:{rrd}")
    assert bridge.wait_for_log("receiving clouds", timeout=60), bridge.log()
    sim.signal(signal.SIGKILL)
    assert bridge.wait_for_log("no cloud for", timeout=30) and bridge.alive(), bridge.log()
    start_sim()
    assert wait_for_match(bridge, "receiving clouds", timeout=120, count=2), bridge.log()  # resumed
    assert bridge.stop() == 0, bridge.log_path.read_text()
    _, logged, _ = final_counts(bridge.log_path.read_text())
    sizes = [len(p) for p in column(recording(rrd)["/fountain/particles"], "Points3D:positions")]
    assert len(sizes) == logged > 0 and min(sizes) > 0


def test_real_simulation_keeps_serving_when_a_bridge_is_killed(start_sim, start_bridge, tmp_path):
    """One bridge dies (SIGKILL); the simulation goes on and the other bridge keeps receiving."""
    sim = start_sim()
    kept = start_bridge("-p", f"rerun:=save:{tmp_path / 'kept.rrd'}", "-p", "report_period:=1.0")
    victim = start_bridge("-p", f"rerun:=save:{tmp_path / 'victim.rrd'}")
    assert kept.wait_for_log("receiving clouds", timeout=60), kept.log()
    assert victim.wait_for_log("receiving clouds", timeout=60), victim.log()
    victim.signal(signal.SIGKILL)
    streaming = r"clouds in the last[^\n]*logged [1-9]"
    reports = len(re.findall(streaming, kept.log()))
    assert wait_for_match(kept, streaming, timeout=30, count=reports + 3), kept.log()
    assert sim.alive() and "no cloud for" not in kept.log(), kept.log() + sim.log()


def test_served_viewer_goes_with_the_bridge_even_when_it_is_killed(start_bridge):
    grpc_port, web_port = free_port(), free_port()
    bridge = start_bridge("-p", "rerun:=serve", "-p", f"serve.grpc_port:={grpc_port}",
                          "-p", f"serve.web_port:={web_port}")
    assert bridge.wait_for_log("web viewer: http://127.0.0.1:", timeout=60), bridge.log()
    assert listening(grpc_port) and listening(web_port)
    os.kill(bridge.pid, signal.SIGKILL)  # the bridge alone, not its process group
    deadline = time.monotonic() + 15
    while (listening(grpc_port) or listening(web_port)) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not listening(grpc_port) and not listening(web_port)
