"""``fountain_bench pipeline``: PointCloud2 encode time and cloud delivery through the bridge into Rerun.

Numbers printed (never asserted):
- encode: ``pointcloud.encode`` of 100k particles, and the bridge's own work on one cloud
  (decode, positions copy, colormap, ``Points3D`` log to a file sink);
- end to end, for each particle count: a synthetic publisher (real process) sends clouds at
  ``--rate`` Hz for ``--seconds`` to a real ``fountain_bridge`` process recording to an .rrd
  (or serving, ``--sink serve``); delivered = clouds found in the recording, per second of
  publishing; dropped = published - delivered.
Targets (issue 4, 2 cores): encode 100k < 2 ms; 50k delivered and logged at >= 30 Hz, < 1 % dropped.

``python -m fountain_sim.bench.pipeline publish --particles N`` runs only the synthetic publisher: a
ballistic fountain (no engine) on the simulation node's topics, with its QoS, stats and geometry. The
tests use it to drive the bridge without the engine.
"""
from __future__ import annotations

import argparse
import functools
import math
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fountain_sim.bench.peers import cpu_text
from fountain_sim.ros.domain import take_domain_id

TARGET_ENCODE_MS = 2.0
TARGET_RATE_HZ = 30.0
TARGET_DROPPED_PCT = 1.0
GRAVITY = np.array([0.0, 0.0, -9.81])
NOZZLE_Z_M = 0.3
#: Synthetic geometry: what ``sim.geometry()`` would give for a small fountain.
GEOMETRY = [
    {"type": "domain", "min": [-1.0, -1.0, 0.0], "max": [1.0, 1.0, 1.6]},
    {"type": "basin", "center": [0.0, 0.0, 0.0], "radius": 0.9, "height": 0.15},
    {"type": "nozzle", "position": [0.0, 0.0, NOZZLE_Z_M], "radius": 0.03, "height": NOZZLE_Z_M},
]
PARTICLE_RADIUS_M = 0.008


@functools.lru_cache(maxsize=4)
def _launches(n: int, seed: int):
    """Per particle: launch velocity (N, 3) [m/s], flight time (N,) [s], age offset [s] (float32)."""
    rng = np.random.default_rng(seed)
    storey = rng.integers(0, 3, n)
    speed = np.array([2.2, 3.0, 3.8])[storey] * (1.0 + 0.03 * rng.standard_normal(n))
    tilt = np.radians(np.array([35.0, 20.0, 5.0])[storey] + 2.0 * rng.standard_normal(n))
    azimuth = rng.uniform(0.0, 2.0 * math.pi, n)
    launch = np.stack([np.sin(tilt) * np.cos(azimuth), np.sin(tilt) * np.sin(azimuth), np.cos(tilt)], 1) * speed[:, None]
    flight = 2.0 * launch[:, 2] / -GRAVITY[2] + 0.15  # up and down to nozzle height, and a little more
    f = np.float32
    return launch.astype(f), flight.astype(f), (rng.uniform(0.0, 1.0, n) * flight).astype(f)


def synthetic_fountain(n: int, t: float, seed: int = 0):
    """N particles of a three-storey ballistic fountain at time t [s]: positions, velocities (N, 3),
    density, pressure, age (N,), float32, SI. Each particle relaunches from the nozzle every flight."""
    launch, flight, offset = _launches(n, seed)
    age = np.fmod(offset + np.float32(t), flight)
    g = GRAVITY.astype(np.float32)
    positions = launch * age[:, None]
    positions += (0.5 * g) * (age * age)[:, None]
    positions[:, 2] += np.float32(NOZZLE_Z_M)
    velocities = launch + g * age[:, None]
    below = positions[:, 2] < 0.0
    positions[below, 2] = 0.0
    velocities[below] = 0.0
    density = np.float32(1000.0) + np.float32(15.0) * np.cos(np.float32(3.0) * age)
    pressure = np.float32(50.0) * (density - np.float32(1000.0))
    return positions, velocities, density, pressure, age


# ---------------------------------------------------------------------------------------------- publisher
def publish(argv: list[str]) -> int:
    """A fake simulation node: clouds at --rate, stats at 5 Hz, the geometry once (transient-local)."""
    ap = argparse.ArgumentParser(prog="fountain_bench pipeline publish")
    ap.add_argument("--particles", type=int, default=10_000)
    ap.add_argument("--rate", type=float, default=30.0, help="clouds per second [Hz]")
    ap.add_argument("--seconds", type=float, default=0.0, help="how long to publish [s]; 0: until Ctrl-C")
    ap.add_argument("--start-time", type=float, default=0.0, help="simulation time of the first cloud [s]")
    ap.add_argument("--wait-subscriber", action="store_true", help="start only once the cloud has a subscriber")
    args, ros_args = ap.parse_known_args(argv)

    import rclpy
    import rclpy.signals
    from fountain_msgs.msg import SimStats
    from rclpy.executors import ExternalShutdownException
    from std_msgs.msg import Header
    from visualization_msgs.msg import MarkerArray

    from ..ros import GEOMETRY_TOPIC, PARTICLES_TOPIC, STATS_TOPIC, pointcloud
    from ..ros.sim_node import GEOMETRY_QOS, PARTICLES_QOS, STATS_QOS, geometry_markers, stamp

    rclpy.init(args=["publish", *ros_args], signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, signal.default_int_handler)  # Ctrl-C and SIGTERM: a clean stop
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    node = rclpy.create_node("fountain_synthetic")
    pub_cloud = node.create_publisher(pointcloud.PointCloud2, PARTICLES_TOPIC, PARTICLES_QOS)
    pub_stats = node.create_publisher(SimStats, STATS_TOPIC, STATS_QOS)
    pub_geometry = node.create_publisher(MarkerArray, GEOMETRY_TOPIC, GEOMETRY_QOS)
    pub_geometry.publish(geometry_markers(GEOMETRY, "fountain", PARTICLE_RADIUS_M))
    sent = 0
    try:
        while args.wait_subscriber and pub_cloud.get_subscription_count() == 0:
            rclpy.spin_once(node, timeout_sec=0.05)
        print(f"publishing {args.particles} particles at {args.rate:g} Hz", flush=True)
        t0 = time.monotonic()
        next_stats = t0
        while rclpy.ok() and (args.seconds <= 0 or sent < round(args.seconds * args.rate)):
            due = t0 + sent / args.rate
            now = time.monotonic()
            if due > now:
                time.sleep(due - now)
            sim_time = args.start_time + sent / args.rate
            header = Header(stamp=stamp(sim_time), frame_id="fountain")
            pub_cloud.publish(pointcloud.encode(header, *synthetic_fountain(args.particles, sim_time)))
            sent += 1
            if time.monotonic() >= next_stats:
                next_stats += 0.2
                pub_stats.publish(SimStats(header=header, step=sent * 10, dt=0.1 / args.rate,
                                           particles_alive=args.particles, particles_capacity=args.particles,
                                           real_time_factor=1.0, solver="synthetic", solver_iterations=1,
                                           stage_names=["publish"], stage_times=[0.001]))
        wall = time.monotonic() - t0
        print(f"published {sent} clouds in {wall:.2f} s", flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        print(f"published {sent} clouds (interrupted)", flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


# ---------------------------------------------------------------------------------------------- benchmark
def _time_ms(fn, repeat: int) -> float:
    """Median wall time of ``fn()`` [ms] over ``repeat`` calls (after one warm-up call)."""
    fn()
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * float(np.median(times))


def bench_encode(n: int, folder: Path) -> None:
    import rerun as rr
    from std_msgs.msg import Header

    from ..ros import pointcloud
    from ..ros.bridge_node import colors_of, percentile_range

    arrays = synthetic_fountain(n, 0.7)
    header = Header(frame_id="fountain")
    encode_ms = _time_ms(lambda: pointcloud.encode(header, *arrays), 50)
    ok = "ok" if encode_ms < TARGET_ENCODE_MS else "MISSED"
    print(f"encode  {n:>7} particles: {encode_ms:7.3f} ms  (target < {TARGET_ENCODE_MS:g} ms: {ok})")

    msg = pointcloud.encode(header, *arrays)
    rec = rr.RecordingStream("fountain_bench")
    rec.save(str(folder / "bridge_work.rrd"))

    def bridge_work():
        points = pointcloud.decode(msg)
        colors = colors_of(points["speed"], *percentile_range(points["speed"]))
        rec.log("fountain/particles", rr.Points3D(pointcloud.xyz(points), colors=colors, radii=[0.01]))

    work_ms = _time_ms(bridge_work, 30)
    rec.flush()
    print(f"bridge  {n:>7} particles: {work_ms:7.3f} ms per cloud (decode, positions, colormap, Points3D log)")


def _count_clouds(path: Path, n: int) -> tuple[int, int]:
    """(rows of fountain/particles, rows among them with exactly n points) in the recording."""
    import pyarrow.compute as pc
    from rerun.chunk import RrdReader

    rows = exact = 0
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path == "/fountain/particles" and not chunk.is_static:
            lengths = pc.list_value_length(chunk.to_record_batch().column("Points3D:positions")).to_numpy()
            rows += len(lengths)
            exact += int((lengths == n).sum())
    return rows, exact


def bench_delivery(n: int, rate: float, seconds: float, sink: str, folder: Path, env: dict) -> dict:
    """One end-to-end run; returns the numbers (also printed)."""
    rrd = folder / f"delivery_{n}.rrd"
    ports = {"grpc": 19876 + os.getpid() % 500, "web": 19090 + os.getpid() % 500}
    sink_arg = f"save:{rrd}" if sink == "save" else "serve"
    bridge_log = open(folder / f"bridge_{n}.log", "w+")
    bridge = subprocess.Popen([sys.executable, "-m", "fountain_sim.ros.bridge_node", "--ros-args",
                               "-p", f"rerun:={sink_arg}", "-p", f"serve.grpc_port:={ports['grpc']}",
                               "-p", f"serve.web_port:={ports['web']}", "-p", "report_period:=3600.0"],
                              stdout=bridge_log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    deadline = time.monotonic() + 30
    while "waiting for clouds" not in Path(bridge_log.name).read_text() and time.monotonic() < deadline:
        time.sleep(0.1)
    pub = subprocess.run([sys.executable, "-m", "fountain_sim.bench.pipeline", "publish", "--particles", str(n),
                          "--rate", str(rate), "--seconds", str(seconds), "--wait-subscriber"],
                         capture_output=True, text=True, env=env, timeout=seconds + 120)
    time.sleep(1.0)
    os.killpg(bridge.pid, signal.SIGINT)
    bridge.wait(timeout=60)
    text = Path(bridge_log.name).read_text()
    m = re.search(r"published (\d+) clouds in ([\d.]+) s", pub.stdout)
    published, wall = (int(m.group(1)), float(m.group(2))) if m else (0, seconds)
    b = re.search(r"clouds received (\d+), logged (\d+), dropped (\d+)", text)
    received, logged, dropped = (int(x) for x in b.groups()) if b else (0, 0, 0)
    if sink == "save":
        in_rrd, exact = _count_clouds(rrd, n)
    else:
        in_rrd = exact = logged
    lost = published - in_rrd
    pct = 100.0 * lost / max(published, 1)
    hz = in_rrd / max(wall, 1e-9)
    ok = "ok" if hz >= TARGET_RATE_HZ * 0.99 and pct < TARGET_DROPPED_PCT else "below target"
    print(f"deliver {n:>7} particles @ {rate:g} Hz: published {published} in {wall:.1f} s "
          f"({published / max(wall, 1e-9):.1f} Hz), bridge received "
          f"{received}, logged {logged}, in Rerun {in_rrd} ({exact} with {n} points) = {hz:.1f} Hz; "
          f"dropped {lost} ({pct:.1f} %)  [{ok}]", flush=True)
    if bridge.returncode != 0 or not b:
        print(f"  bridge exit {bridge.returncode}; log {bridge_log.name}", flush=True)
    return {"particles": n, "published": published, "received": received, "logged": logged, "in_rerun": in_rrd,
            "hz": hz, "dropped_pct": pct}


def main(argv: list[str]) -> int:
    if argv and argv[0] == "publish":
        return publish(argv[1:])
    ap = argparse.ArgumentParser(prog="fountain_bench pipeline", description=__doc__.split("\n\n")[0])
    ap.add_argument("--particles", default="10000,50000,100000", help="comma-separated particle counts")
    ap.add_argument("--rate", type=float, default=30.0, help="publish rate [Hz]")
    ap.add_argument("--seconds", type=float, default=10.0, help="publishing time per count [s]")
    ap.add_argument("--sink", choices=("save", "serve"), default="save", help="bridge sink (serve: no .rrd count)")
    ap.add_argument("--encode-only", action="store_true", help="only the in-process timings")
    args = ap.parse_args(argv)
    counts = [int(x) for x in args.particles.split(",") if x]
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    lock = None
    if "ROS_DOMAIN_ID" not in env:
        domain, lock = take_domain_id(range(101, 200))
        env["ROS_DOMAIN_ID"] = str(domain)
    print(f"fountain_bench pipeline: {cpu_text()}, load {os.getloadavg()[0]:.2f}, "
          f"ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']}", flush=True)
    with tempfile.TemporaryDirectory(prefix="fountain_pipeline_") as tmp:
        folder = Path(tmp)
        bench_encode(100_000, folder)
        if not args.encode_only:
            for n in counts:
                bench_delivery(n, args.rate, args.seconds, args.sink, folder, env)
    del lock
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
