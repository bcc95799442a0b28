"""``fountain_bench realtime``: the largest fountain that runs in real time, and the node's start-up.

Real time. The real node (``fountain_sim``, 30 Hz clouds, the given thread count) and the real bridge
(``fountain_bridge`` recording to an .rrd file, so no viewer or port is needed) run the ``fountain``
scene with more water in its basin: the count is set by the basin's water depth (the wall is raised
to stay 0.05 m above it), the jets and the emitter stay as they are. After the emitted particles have
reached their steady number (one lifetime, 4 s), ``/fountain/stats`` and ``/fountain/particles`` are
read for a window of wall time: the run holds when the simulated time advanced at least 0.98 x the
wall time (the node paces itself to 1.0 exactly when it keeps up) and clouds arrived at >= 29 Hz.
The table gives the particles emitted per simulated second too: the emitter places none where it would
overlap another (``emitter.clearance``), so a crowded nozzle emits fewer than its rate.
Counts are tried upwards until one fails; then ``--refine`` bisections between the largest count that
held and the first that did not, as far as the basin water, which comes in whole layers of particles,
has a fountain between them. ``--rounds R`` launches each count R times in a row and judges it by the
round with the median factor (the lower of the two middle ones for an even R): the same fountain at the
same settings ran at 0.67-0.88 x real time in five launches within twelve minutes (fourteenth session).

``--engine`` times the engine alone on each count, and prints what sizes its step (``step_limits``).
``--engine-after`` times it after each round too, in this process on the same fountain (300 steps after
one lifetime): the machine's speed varies by up to 2x from minute to minute here (docs/speed.md), so
each round's factor stands beside what the engine alone reached in the same minute.

Start-up. With the compile cache warm (a first launch warms it), the wall time from launching the
node to the first cloud arriving on ``/fountain/particles``.

ROS: discovery on localhost only, and a ROS_DOMAIN_ID of its own (``fountain_sim.ros.domain``).
"""
from __future__ import annotations

import argparse
import functools
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from fountain_sim.bench.peers import (ROOT, at_least_one, joined, load_line, middle_round, threads_text,
                                      update_readme)
from fountain_sim.ros.domain import take_domain_id

WORK = ROOT / "build" / "realtime"
#: steady count of emitted particles (rate 300/s x lifetime 4 s) and how long it takes to get there
EMITTER_LIFETIME_S = 4.0
HOLD_FACTOR = 0.98
HOLD_CLOUD_HZ = 29.0


@functools.lru_cache(maxsize=None)  # the bisection asks for a count's fountain before it runs it
def fountain_with(count: int, solver: str | None = None, cfl: float | None = None,
                  step_speed: str | None = None) -> tuple[Path, int]:
    """A fountain scene file whose basin water plus steady spray is about ``count`` particles (run by
    ``solver`` with its default settings, else the scene's own); ``cfl`` sets ``time.cfl`` and scales
    ``time.dt_max`` with it, as the accuracy sweep does (``validation.set_cfl``); ``step_speed`` sets
    ``time.step_speed``. Returns (path, particles at start)."""
    from fountain_sim.sph import Scene, Simulation
    from fountain_sim.validation import set_cfl

    base = Scene.load("fountain")
    if solver and solver != base.solver:
        base = base.with_solver(solver)
    data = base.to_dict()
    if cfl is not None:
        set_cfl(data, cfl)
    if step_speed is not None:
        data.setdefault("time", {})["step_speed"] = step_speed
    emitted = int(data["emitter"].get("rate", 300.0) * data["particles"]["lifetime"])
    depth0 = data["fluid_blocks"][0]["depth"]
    per_metre = Simulation(base).initial_count / depth0
    s = data["fluid"]["spacing"]
    depth = max(s, round(max(count - emitted, s * per_metre) / per_metre / s) * s)
    data["fluid_blocks"][0]["depth"] = depth
    basin = next(b for b in data["boundaries"] if b["type"] == "basin")
    basin["height"] = max(basin["height"], depth + 0.05)
    tag = f"{count}_{base.solver}" + (f"_cfl{cfl:g}" if cfl is not None else "") + (f"_{step_speed}" if step_speed else "")
    data["name"] = f"fountain_{tag}"
    data["description"] = f"fountain with {depth:.3f} m of water in the basin (fountain_bench realtime)"
    data["particles"]["max_count"] = 2 * count + emitted + 1000  # room for the water while it is counted
    initial = Simulation(Scene.from_dict(data)).initial_count
    data["particles"]["max_count"] = initial + emitted + 500
    WORK.mkdir(parents=True, exist_ok=True)
    path = WORK / f"fountain_{tag}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    Scene.load(str(path))  # validates
    return path, initial


class Listener:
    """Counts clouds and keeps (receive time, sim time, alive, achieved factor, emitted so far) of every
    SimStats."""

    def __init__(self):
        import rclpy
        from fountain_msgs.msg import SimStats
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from sensor_msgs.msg import PointCloud2

        from fountain_sim.ros import PARTICLES_TOPIC, STATS_TOPIC
        from fountain_sim.ros.sim_node import PARTICLES_QOS, STATS_QOS

        rclpy.init(args=[])
        self.node = Node("fountain_bench_realtime")
        self.lock = threading.Lock()
        self.clouds: list[tuple[float, int]] = []
        self.stats: list[tuple[float, float, int, float, int]] = []
        self.node.create_subscription(PointCloud2, PARTICLES_TOPIC, self._cloud, PARTICLES_QOS)
        self.node.create_subscription(SimStats, STATS_TOPIC, self._stats, STATS_QOS)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _cloud(self, msg) -> None:
        with self.lock:
            self.clouds.append((time.monotonic(), msg.width * msg.height))

    def _stats(self, msg) -> None:
        with self.lock:
            self.stats.append((time.monotonic(), msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec,
                               msg.particles_alive, msg.real_time_factor, msg.particles_emitted))

    def clear(self) -> None:
        with self.lock:
            self.clouds.clear()
            self.stats.clear()

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        self.thread.join(timeout=5.0)
        self.node.destroy_node()
        rclpy.try_shutdown()


def launch(argv: list[str], log: Path) -> subprocess.Popen:
    return subprocess.Popen(argv, stdout=open(log, "w"), stderr=subprocess.STDOUT, cwd=str(ROOT),
                            env=dict(os.environ, PYTHONUNBUFFERED="1"), start_new_session=True)


def stop(proc: subprocess.Popen) -> None:
    """SIGINT the process group we started, then SIGKILL after 15 s."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)


def node_argv(scene: str, threads: int) -> list[str]:
    return ["fountain_sim", "--ros-args", "-p", f"scene:={scene}", "-p", f"threads:={threads}",
            "-p", "publish_rate:=30.0"]


def wait_for(cond, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return True
        time.sleep(0.05)
    return False


def startup(listener: Listener, threads: int) -> float:
    """Seconds from launching the node (default fountain scene) to the first cloud received."""
    listener.clear()
    t0 = time.monotonic()
    proc = launch(node_argv("fountain", threads), WORK / "startup.log")
    try:
        if not wait_for(lambda: bool(listener.clouds) or proc.poll() is not None, 120.0) or not listener.clouds:
            raise RuntimeError(f"no cloud from the node (log {WORK / 'startup.log'})")
        return listener.clouds[0][0] - t0
    finally:
        stop(proc)


def realtime_run(listener: Listener, count: int, solver: str | None, threads: int, window_s: float,
                 bridge: bool, cfl: float | None = None, step_speed: str | None = None) -> dict:
    """Run the node (and bridge) on the fountain of about ``count`` particles; measure a window."""
    path, initial = fountain_with(count, solver, cfl, step_speed)
    listener.clear()
    procs = [launch(node_argv(str(path), threads), WORK / f"node_{count}.log")]
    rrd = WORK / f"bridge_{count}.rrd"
    if bridge:
        procs.append(launch(["fountain_bridge", "--ros-args", "-p", f"rerun:=save:{rrd}"], WORK / f"bridge_{count}.log"))
    try:
        if not wait_for(lambda: bool(listener.clouds) or procs[0].poll() is not None, 120.0) or not listener.clouds:
            raise RuntimeError(f"no cloud from the node (log {WORK / f'node_{count}.log'})")
        time.sleep(EMITTER_LIFETIME_S + 1.0)  # the spray reaches its steady number
        listener.clear()
        time.sleep(window_s)
        with listener.lock:
            stats, clouds = list(listener.stats), list(listener.clouds)
        if any(p.poll() is not None for p in procs):
            raise RuntimeError(f"a process exited early (logs in {WORK})")
    finally:
        for p in procs:
            stop(p)
        rrd.unlink(missing_ok=True)
    if len(stats) < 2 or len(clouds) < 2:
        raise RuntimeError("too few messages in the window")
    factor = (stats[-1][1] - stats[0][1]) / (stats[-1][0] - stats[0][0])
    hz = (len(clouds) - 1) / (clouds[-1][0] - clouds[0][0])
    particles = round(sum(s[2] for s in stats) / len(stats))
    emitted = (stats[-1][4] - stats[0][4]) / (stats[-1][1] - stats[0][1])
    return {"count": count, "particles": particles, "initial": initial, "factor": factor,
            "factor_min": min(s[3] for s in stats), "cloud_hz": hz, "emitted_per_s": emitted,
            "holds": factor >= HOLD_FACTOR and hz >= HOLD_CLOUD_HZ}


def engine_run(count: int, solver: str | None, threads: int, steps: int = 500, cfl: float | None = None,
               emit: bool = True, step_speed: str | None = None, limits: bool = True) -> dict:
    """The engine alone (no node, no ROS) on the same fountain: after one lifetime, ``steps`` steps
    timed in this process; ms per step, mean dt, the real-time factor it could reach and the stages,
    particles emitted per simulated second, and at the end how many particles were emitted ones and how
    many had no fluid or wall neighbour; then what sizes its step (``step_limits``).
    ``emit=False``: the same basin water with the emitter at rate 0 (what the spray costs is the rest);
    ``limits=False``: no ``step_limits``."""
    import numba

    from fountain_sim.sph import Scene, Simulation
    from fountain_sim.sph.state import EMITTED

    numba.set_num_threads(threads or numba.config.NUMBA_NUM_THREADS)
    scene = Scene.load(str(fountain_with(count, solver, cfl, step_speed)[0]))
    sim = Simulation(scene if emit else scene.with_overrides({"emitter.rate": 0.0}))
    sim.advance(EMITTER_LIFETIME_S)
    stages: dict[str, float] = {}
    e0 = sim.stats()["emitted"]
    t0, s0 = time.perf_counter(), sim.time
    for _ in range(steps):
        sim.step()
        for k, v in sim.stage_s.items():
            stages[k] = stages.get(k, 0.0) + v
    wall = time.perf_counter() - t0
    n, nl = sim.pool.n, sim.neighbours
    out = {"particles": n, "ms_per_step": 1e3 * wall / steps, "dt_ms": 1e3 * (sim.time - s0) / steps,
           "factor": (sim.time - s0) / wall, "stages_ms": {k: 1e3 * v / steps for k, v in stages.items()},
           "emitted": int((sim.pool.arrays["kind"][:n] == EMITTED).sum()),
           "isolated": int(((nl.count[:n] == 0) & (nl.wall_count[:n] == 0)).sum()),
           "emitted_per_s": (sim.stats()["emitted"] - e0) / (sim.time - s0)}
    if nl is not None and limits:
        out["limits"] = step_limits(sim, max(steps // 5, 20))
    return out


def step_limits(sim, steps: int) -> dict:
    """What sizes the time step, over ``steps`` more (untimed) steps, each followed by the density of its
    new positions so that the neighbour counts are the ones the next step's CFL condition sees: the
    fastest particle with a fluid or wall neighbour (the speed ``Simulation.choose_dt`` divides by), how
    often that was a particle emitted in the last two steps, the largest relative speed of a neighbour
    pair (fluid pairs, and a particle against its static wall neighbours) and the largest speed at which
    such a pair closes in (``time.step_speed: closing``'s speed, ``simulation._closing_speed``: the jets
    leave the nozzle's wall and each other at speed). Each is the speed a CFL rule would size the
    step by, with the solver's sound speed added as ``choose_dt`` adds it; a rule on pairs must still
    bound how far a particle moves towards one not yet its neighbour, as the closing rule does (the
    lone-particle limit, (support_factor - 1 - cfl) spacings a step). Speeds are medians over the steps
    [m/s]."""
    from fountain_sim.sph.invariants import refresh_density
    from fountain_sim.sph.simulation import _closing_speed
    from fountain_sim.sph.state import EMITTED

    cfl_speed, relative, closes, fresh = [], [], [], 0
    for _ in range(steps):
        sim.step()
        refresh_density(sim)
        a, n, nl = sim.pool.arrays, sim.pool.n, sim.neighbours
        x, v = a["position"][:n], a["velocity"][:n]
        speed = np.linalg.norm(v, axis=1)
        count, walls = nl.count[:n], nl.wall_count[:n]
        coupled = np.flatnonzero((count > 0) | (walls > 0))
        if coupled.size == 0:
            continue
        k = coupled[np.argmax(speed[coupled])]
        cfl_speed.append(speed[k])
        fresh += bool(a["kind"][k] == EMITTED and a["age"][k] <= 2.0 * sim.dt)
        listed = np.arange(nl.nbr.shape[1])[None, :] < count[:, None]
        i, j = np.nonzero(listed)[0], nl.nbr[:n][listed]
        pair = float(np.linalg.norm(v[i] - v[j], axis=1).max()) if i.size else 0.0
        relative.append(max(pair, float(speed[walls > 0].max()) if (walls > 0).any() else 0.0))  # walls at rest
        closes.append(_closing_speed(x, v, n, nl.nbr, nl.count, sim.walls.position, nl.wall_nbr, nl.wall_count))
    cfl, c, s = sim.values["time.cfl"], sim.solver.sound_speed(), sim.spacing

    def allowed(speed: float) -> float:
        return 1e3 * min(sim.values["time.dt_max"], cfl * s / (c + speed)) if c + speed > 0 else math.nan

    rel, close = (float(np.median(x)) if x else 0.0 for x in (relative, closes))
    return {"steps": steps, "cfl_speed": float(np.median(cfl_speed)) if cfl_speed else 0.0,
            "fresh_fraction": fresh / max(len(cfl_speed), 1), "relative_speed": rel,
            "relative_dt_ms": allowed(rel), "closing_speed": close, "closing_dt_ms": allowed(close)}


def median_run(runs: list[dict]) -> dict:
    """The round with the median real-time factor (the lower middle one for an even count), with every
    round's factor in ``round_factors`` (in the order run)."""
    row = dict(middle_round(runs, "factor"))
    row["round_factors"] = [r["factor"] for r in runs]
    row["round_engine"] = [r["engine_factor"] for r in runs if "engine_factor" in r]
    return row


def bisect_counts(holds, lo: int, hi: int, steps: int) -> int:
    """Narrow the largest count that holds between ``lo`` (held) and ``hi`` (did not) with up to ``steps``
    bisections; ``holds(count)`` runs one count (True / False, or None if the run failed, which stops
    the search). Returns the largest count found to hold."""
    for _ in range(steps):
        mid = (lo + hi) // 2
        if mid in (lo, hi):
            break
        ok = holds(mid)
        if ok is None:
            break
        lo, hi = (mid, hi) if ok else (lo, mid)
    return lo


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fountain_bench realtime", description=__doc__.splitlines()[0])
    parser.add_argument("--counts", type=int, nargs="+", default=[1500, 3000, 5000, 8000, 10000, 12000],
                        help="particle counts to try, ascending (basin water + steady spray)")
    parser.add_argument("--window", type=float, default=6.0, help="wall seconds measured per count")
    parser.add_argument("--threads", type=at_least_one, default=2, help="the node's numba threads")
    parser.add_argument("--solver", choices=("wcsph", "dfsph"), help="run the fountain with this solver "
                        "(its default settings) instead of the scene's own")
    parser.add_argument("--cfl", type=float, help="the time-step factor time.cfl (the scene's: 0.4), with "
                        "time.dt_max scaled by cfl / 0.4: an accuracy knob whose price the accuracy sweep measures")
    parser.add_argument("--step-speed", choices=("particle", "closing"), help="the speed the CFL condition "
                        "takes (time.step_speed; the scene's: particle): an accuracy knob the accuracy sweep prices")
    parser.add_argument("--refine", type=int, default=2, help="after the ascending counts, this many bisections "
                        "between the largest count that held and the first that did not")
    parser.add_argument("--no-bridge", action="store_true", help="run the node alone")
    parser.add_argument("--startup-runs", type=int, default=2, help="launches timed (the first warms the cache)")
    parser.add_argument("--rounds", type=at_least_one, default=1, help="launches of each count, in a row; the count is "
                        "judged by the round with the median factor")
    parser.add_argument("--engine", action="store_true", help="time the engine alone on each count instead "
                        "(no node, no bridge): ms per step, dt, the factor it could reach, per-stage ms")
    parser.add_argument("--engine-after", action="store_true", help="after each round, time the engine alone on the "
                        "same fountain in this process (no node, no bridge): what the machine gave in that minute")
    parser.add_argument("--no-emitter", action="store_true", help="with --engine: the same basin water with the "
                        "emitter at rate 0, so what the emitted water costs is the difference")
    parser.add_argument("--quick", action="store_true", help="one small count, a 2 s window, one start-up")
    parser.add_argument("--readme", action="store_true", help="write the results into README.md's speed section")
    args = parser.parse_args(argv)
    if args.quick:
        args.counts, args.window, args.startup_runs = [3000], 2.0, 1
    what = (args.solver or "its own solver") + (f", cfl {args.cfl:g}" if args.cfl is not None else "") + \
        (f", step speed {args.step_speed}" if args.step_speed else "")
    if args.no_emitter and not args.engine:
        parser.error("--no-emitter needs --engine")
    if args.engine_after and args.engine:
        parser.error("--engine-after goes with the node's rounds, not with --engine")
    from fountain_sim.sph import Scene

    rate = Scene.load("fountain").values["emitter.rate"]  # [particles/s], the same in every count's fountain
    if args.engine:
        what += ", emitter off" if args.no_emitter else ""
        print(f"fountain_bench realtime --engine: fountain ({what}), engine alone, "
              f"{threads_text(args.threads)}; {load_line()}")
        for count in args.counts:
            r = engine_run(count, args.solver, args.threads, steps=100 if args.quick else 500, cfl=args.cfl,
                           emit=not args.no_emitter, step_speed=args.step_speed)
            stages = ", ".join(f"{k} {v:.3f}" for k, v in r["stages_ms"].items() if v >= 0.0005)
            print(f"{count:>6}: {r['particles']} particles ({r['emitted']} emitted, {r['isolated']} without a "
                  f"neighbour), {r['ms_per_step']:.3f} ms/step, dt {r['dt_ms']:.3f} ms, "
                  f"{r['factor']:.3f} x real time; stages ms: {stages}")
            if not args.no_emitter:
                print(f"        emitted {r['emitted_per_s']:.0f} per simulated s (the scene's rate {rate:g})")
            lim = r.get("limits")
            if lim:
                print(f"        step, over {lim['steps']} more steps (medians): the fastest particle with a "
                      f"neighbour {lim['cfl_speed']:.2f} m/s (emitted in the last two steps in "
                      f"{100 * lim['fresh_fraction']:.0f} % of them); the fastest neighbour pair or wall contact "
                      f"{lim['relative_speed']:.2f} m/s apart, so a CFL rule on relative speeds would "
                      f"allow {lim['relative_dt_ms']:.3f} ms; the fastest closing in at {lim['closing_speed']:.2f} "
                      f"m/s, {lim['closing_dt_ms']:.3f} ms; real time needs <= {r['dt_ms']:.3f} ms per step")
        print(f"after the runs: {load_line()}")
        return 0
    domain, _lock = take_domain_id()
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    WORK.mkdir(parents=True, exist_ok=True)
    bridge = not args.no_bridge
    print(f"fountain_bench realtime: fountain ({what}), 30 Hz clouds, bridge {'on (recording to .rrd)' if bridge else 'off'}, "
          f"{threads_text(args.threads)}, ROS_DOMAIN_ID {domain}; {load_line()}")
    listener = Listener()
    try:
        starts = [startup(listener, args.threads) for _ in range(args.startup_runs)]
        print(f"start-up, launch to first cloud: {', '.join(f'{s:.2f} s' for s in starts)} "
              f"(the first run {'may include' if len(starts) > 1 else 'includes any'} compiling)")
        print(f"{'asked':>6} {'alive':>6} {'at start':>8} {'sim s/wall s':>12} {'min factor':>10} {'clouds Hz':>9} "
              f"{'emitted/s':>9}  holds")
        rows = []

        def run(count: int) -> dict | None:
            runs = []
            for _ in range(args.rounds):
                try:
                    runs.append(realtime_run(listener, count, args.solver, args.threads, args.window, bridge,
                                             args.cfl, args.step_speed))
                except RuntimeError as e:
                    print(f"{count:>6} failed: {e}")
                    return None
                if args.engine_after:
                    runs[-1]["engine_factor"] = engine_run(count, args.solver, args.threads, steps=300, cfl=args.cfl,
                                                           step_speed=args.step_speed, limits=False)["factor"]
            r = median_run(runs)
            rows.append(r)
            each = f"rounds {joined(r['round_factors'], 3)}" if len(runs) > 1 else ""
            if r["round_engine"]:
                each += ("; " if each else "") + f"engine alone after each {joined(r['round_engine'], 3)}"
            each = f"  ({each})" if each else ""
            print(f"{count:>6} {r['particles']:>6} {r['initial']:>8} {r['factor']:>12.3f} {r['factor_min']:>10.3f} "
                  f"{r['cloud_hz']:>9.1f} {r['emitted_per_s']:>9.0f}  {'yes' if r['holds'] else 'no'}{each}")
            return r

        for count in args.counts:
            r = run(count)
            if r is None or not r["holds"]:
                break
        held_counts = [r["count"] for r in rows if r["holds"]]
        failed_counts = [r["count"] for r in rows if not r["holds"]]
        if held_counts and failed_counts:
            def holds(count: int) -> bool | None:
                # the basin water comes in whole layers: a count whose fountain is one already run has
                # nothing between it and its neighbour
                if fountain_with(count, args.solver, args.cfl, args.step_speed)[1] in {r["initial"] for r in rows}:
                    return None
                r = run(count)
                return None if r is None else r["holds"]

            bisect_counts(holds, held_counts[-1], failed_counts[0], args.refine)
    finally:
        listener.close()
    rows.sort(key=lambda r: r["count"])
    held = [r for r in rows if r["holds"]]
    best = f"{held[-1]['particles']} particles" if held else "none of the counts tried"
    summary = f"largest that holds real time (>= {HOLD_FACTOR} sim s per wall s, >= {HOLD_CLOUD_HZ:g} Hz clouds): {best}"
    print(summary)
    print(f"after the runs: {load_line()}")
    if args.readme:
        cmd = ("fountain_bench realtime " + " ".join(argv)).strip()
        lines = [f"**Real time and start-up** (`{cmd}`; fountain, {what}, node + "
                 f"{'bridge' if bridge else 'no bridge'}, {threads_text(args.threads)}"
                 + (f", each count launched {args.rounds} times and judged by its median round" if args.rounds > 1 else "")
                 + "; "
                 f"{load_line(' at the end')}):", "",
                 f"| particles alive | sim s / wall s | clouds Hz | emitted per sim s (scene: {rate:g}) | holds |"
                 + (" each round's sim s / wall s |" if args.rounds > 1 else "")
                 + (" the engine alone after each round (sim s / wall s) |" if args.engine_after else ""),
                 "|---|---|---|---|---|" + ("---|" if args.rounds > 1 else "") + ("---|" if args.engine_after else "")]
        lines += [f"| {r['particles']} | {r['factor']:.3f} | {r['cloud_hz']:.1f} | {r['emitted_per_s']:.0f} | "
                  f"{'yes' if r['holds'] else 'no'} |"
                  + (f" {joined(r['round_factors'], 3)} |" if args.rounds > 1 else "")
                  + (f" {joined(r['round_engine'], 3)} |" if args.engine_after else "")
                  for r in rows]
        lines += ["", f"- {summary}", f"- start-up, launch to first cloud (cache warm): {starts[-1]:.2f} s"]
        cfl = (f"-cfl{args.cfl:g}" if args.cfl is not None else "") + (f"-{args.step_speed}" if args.step_speed else "")
        update_readme(f"realtime-{args.solver or 'scene'}-t{args.threads}{cfl}", lines)
    return 0 if rows else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
