"""launch_scripts/fountain: both nodes as real processes, live parameter control through the ROS
parameter services, and the Rerun recording read back from the .rrd afterwards."""
from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest
from fountain_msgs.msg import SimStats
from fountain_msgs.srv import LoadScene
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rerun.chunk import RrdReader
from sensor_msgs.msg import PointCloud2

from fountain_sim.ros import FIRST_CLOUD_LOG, PARTICLES_TOPIC, STATS_TOPIC

ROOT = Path(__file__).resolve().parents[2]
LAUNCH = str(ROOT / "launch_scripts/fountain")
NODE = "/fountain_sim"
RELIABLE = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE)


def t(stamp) -> float:
    return stamp.sec + 1e-9 * stamp.nanosec


def us(stamp) -> int:
    """A stamp in microseconds (the recording's sim_time may round the nanoseconds)."""
    return round(stamp.sec * 1_000_000 + stamp.nanosec / 1000)


def recorded(path: Path, entity: str, component: str) -> dict[int, list]:
    """sim_time [us] -> the component's value (a list) for every logged row of ``entity``."""
    rows = {}
    for chunk in RrdReader(path).stream().to_chunks():
        if chunk.entity_path != entity or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        times = batch.column("sim_time").cast("int64").to_pylist()
        values = batch.column(component).to_pylist()
        for ns, value in zip(times, values):
            rows[round(ns / 1000)] = value
    return rows


def children(pid: int) -> dict[str, int]:
    """Direct children of ``pid`` by console-script name (fountain_sim, fountain_bridge)."""
    found = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        for child in (task / "children").read_text().split():
            argv = Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0")
            names = [Path(a.decode()).name for a in argv[:2]]
            for name in ("fountain_sim", "fountain_bridge"):
                if name in names:
                    found[name] = int(child)
    return found


def _slope(samples):
    (t0, n0), (t1, n1) = samples[0], samples[-1]
    return (n1 - n0) / (t1 - t0)


def test_headless_run_is_controlled_live_and_recorded(spawn, ros, tmp_path):
    rrd = tmp_path / "run.rrd"
    params = tmp_path / "params.yaml"
    params.write_text("fountain_sim:\n  ros__parameters:\n    paused: true\n    emitter: {rate: 100}\n")
    proc = spawn([LAUNCH, "--headless", "--scene", "jet", "--rerun", f"save:{rrd}", "--params-file", str(params)],
                 name="fountain")
    assert proc.wait_for_log(FIRST_CLOUD_LOG, timeout=300), proc.log()
    clouds = ros.collect(PointCloud2, PARTICLES_TOPIC, RELIABLE)
    stats = ros.collect(SimStats, STATS_TOPIC, RELIABLE)
    # paused, the node still sends its cloud once a second: the bridge has it before the run starts
    assert proc.wait_for_log("receiving clouds on", timeout=60), proc.log()

    assert ros.set_param(NODE, "paused", "false").successful
    assert ros.spin_until(lambda: clouds and t(clouds[-1].header.stamp) >= 0.9, timeout=120), proc.log()
    assert ros.set_param(NODE, "emitter.rate", "450").successful  # as `ros2 param set` sends it: an integer
    changed_at = t(clouds[-1].header.stamp)
    refused = ros.set_param(NODE, "emitter.rate", "-20")
    assert not refused.successful
    assert refused.reason == "emitter.rate: -20 is out of range (allowed: a number in [0, 1e+06] 1/s)"
    assert ros.get_param(NODE, "emitter.rate") == 450.0

    broken = ros.call(LoadScene, f"{NODE}/load_scene", LoadScene.Request(yaml="name: b\nemitter: {rate: fast}\n"))
    assert not broken.success and broken.message.startswith("emitter.rate: expected a number, got str 'fast'")
    assert ros.spin_until(lambda: t(clouds[-1].header.stamp) >= changed_at + 1.0, timeout=120), proc.log()
    assert proc.alive()
    assert proc.stop() == 0  # Ctrl-C: both stop cleanly
    log = proc.log_path.read_text()
    assert "Traceback" not in log

    def widths(lo, hi):
        return [(t(c.header.stamp), c.width) for c in clouds if lo <= t(c.header.stamp) <= hi]
    assert _slope(widths(0.2, 0.85)) == pytest.approx(100, rel=0.25)
    assert _slope(widths(changed_at + 0.2, changed_at + 1.0)) > 300

    published = {us(c.header.stamp): c.width for c in clouds}
    points = recorded(rrd, "/fountain/particles", "Points3D:positions")
    assert len(points) >= 30, "too few clouds in the recording"
    matched = {ts: len(p) for ts, p in points.items() if ts in published}
    assert len(matched) >= 0.8 * len(points), (len(matched), len(points))
    assert all(n == published[ts] for ts, n in matched.items())
    assert max(matched.values()) > 300  # the recording saw the fountain grow

    alive = recorded(rrd, "/stats/particles/alive", "Scalars:scalars")
    sent = {us(s.header.stamp): s.particles_alive for s in stats}
    both = [ts for ts in alive if ts in sent]
    assert len(both) >= 5
    assert all(alive[ts] == [float(sent[ts])] for ts in both)


def test_one_node_dying_stops_the_other_and_duration_stops_both(spawn, tmp_path):
    proc = spawn([LAUNCH, "--headless", "--scene", "jet", "--rerun", f"save:{tmp_path / 'a.rrd'}"], name="fountain")
    assert proc.wait_for_log(FIRST_CLOUD_LOG, timeout=300), proc.log()
    assert proc.wait_for_log("recording to", timeout=60), proc.log()
    nodes = children(proc.pid)
    assert set(nodes) == {"fountain_sim", "fountain_bridge"}, nodes
    os.kill(nodes["fountain_sim"], signal.SIGKILL)
    assert proc.popen.wait(timeout=60) == 1
    assert "fountain: fountain_sim exited (status 137); stopping fountain_bridge" in proc.log()
    with pytest.raises(ProcessLookupError):
        os.kill(nodes["fountain_bridge"], 0)

    proc = spawn([LAUNCH, "--headless", "--scene", "jet", "--solver", "dfsph", "--duration", "12", "--rerun",
                  f"save:{tmp_path / 'b.rrd'}"], name="fountain")
    assert proc.popen.wait(timeout=300) == 0, proc.log()
    assert "fountain: --duration 12 s reached; stopping fountain_sim fountain_bridge" in proc.log()
    assert FIRST_CLOUD_LOG in proc.log() and (tmp_path / "b.rrd").stat().st_size > 0
    assert "scene 'jet': solver dfsph" in proc.log()  # --solver: the node's solver parameter


@pytest.mark.parametrize("args,message", [
    (["--bogus"], "unknown argument '--bogus'"),
    (["--duration", "soon"], "--duration: 'soon' is not a number of seconds > 0"),
    (["--rerun", "tv"], "--rerun: 'tv' (allowed: spawn | serve | save:PATH | connect:URL)"),
    (["--headless", "--rerun", "spawn"], "--headless and --rerun spawn contradict each other"),
    (["--params-file", "/nonexistent.yaml"], "--params-file: cannot read '/nonexistent.yaml'"),
    (["--scene"], "--scene needs a value"),
    (["--solver"], "--solver needs a value"),
])
def test_bad_arguments_are_refused_before_anything_starts(args, message):
    done = subprocess.run([LAUNCH, *args], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and message in done.stderr
