"""``fountain_bench scaling``: cost per step from 10k to 200k particles, its fitted exponent, memory.

Growth: the peer dam break (``fountain_bench peers``' case) rescaled to an n^3 block at the same
spacing, the whole tank scaled with it, for n^3 from about 10k to 200k fluid particles. Each size runs
in a fresh process (so its peak RSS is its own): a few untimed warm-up steps, then the median ms per
step; the exponent is the least-squares slope of log(ms/step) against log(fluid particles). Walls grow
as n^2, so the boundary-particle count is printed too. ``--rounds`` (default 3) measures every size that
many times, the sizes in turn, and takes each size's median over its rounds: the same steps of the same
flow each time, so a busy minute moves one round of each size, not one size (a single pass gave
the 10k size 3.3, 5.8 and 4.9 ms a step in three runs a minute apart, and exponents from 0.93 to 1.09).

Memory: the ``fountain`` scene with its lifetime cut to 0.5 s, so that the pool recycles within the
run: resident memory after a warm-up second, then sampled every 0.25 s of simulated time; steady means
it stays flat while particles keep being retired and re-emitted.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time

import numpy as np

from fountain_sim.bench.peers import (ROOT, at_least_one, case_scene, joined, load_line, middle_round, threads_text,
                                      update_readme)

DEFAULT_SIZES = (10_000, 20_000, 50_000, 100_000, 200_000)


def rss_mb() -> tuple[float, float]:
    """(resident, peak resident) memory of this process [MiB], from /proc/self/status."""
    found = {}
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(("VmRSS:", "VmHWM:")):
                key, kb = line.split()[:2]
                found[key] = int(kb) / 1024.0
    return found["VmRSS:"], found["VmHWM:"]


def _set_threads(threads: int) -> None:
    import numba

    numba.set_num_threads(threads)


def one_size(n_side: int, solver: str, steps: int, warmup: int, threads: int) -> dict:
    """Median ms/step of the n_side^3 dam break (run in its own process by ``main``)."""
    from fountain_sim.sph import Simulation

    _set_threads(threads)
    t0 = time.perf_counter()
    sim = Simulation(case_scene(solver, n_side))
    build_s = time.perf_counter() - t0
    for _ in range(warmup):
        sim.step()
    rss_warm, _ = rss_mb()
    walls, stages, iters = [], [], []
    for _ in range(steps):
        sim.step()
        st = sim.stats()
        walls.append(st["step_wall_s"])
        stages.append(st["stage_s"])
        iters.append(st["solver_iterations"])
    rss_end, peak = rss_mb()
    st = sim.stats()
    stage_ms = {k: 1e3 * float(np.median([s.get(k, 0.0) for s in stages])) for k in stages[-1]}
    return {"fluid": st["alive"], "boundary": st["boundary_particles"], "ms_per_step": 1e3 * float(np.median(walls)),
            "ms_min": 1e3 * float(np.min(walls)),
            "iterations": float(np.mean(iters)), "stage_ms": stage_ms, "build_s": build_s,
            "rss_warm_mb": rss_warm, "rss_end_mb": rss_end, "peak_rss_mb": peak}


def memory_run(warm_s: float, window_s: float, threads: int) -> dict:
    """Resident memory of the fountain (lifetime 0.5 s) after ``warm_s``, then every 0.25 s for ``window_s``."""
    from fountain_sim.sph import Scene, Simulation

    _set_threads(threads)
    sim = Simulation(Scene.load("fountain").with_overrides({"particles.lifetime": 0.5}))
    sim.advance(warm_s)
    samples = [rss_mb()[0]]
    recycled0 = sim.stats()["recycled"]
    t = 0.0
    while t < window_s - 1e-9:
        sim.advance(0.25)
        t += 0.25
        samples.append(rss_mb()[0])
    st = sim.stats()
    return {"samples_mb": samples, "alive": st["alive"], "recycled_in_window": st["recycled"] - recycled0,
            "steps": st["step"], "peak_rss_mb": rss_mb()[1]}


def _child(args: list[str]) -> dict:
    """Run ``--child ...`` of this module in a fresh interpreter; returns its JSON line."""
    env = dict(os.environ, NUMBA_NUM_THREADS=os.environ.get("NUMBA_NUM_THREADS", "2"))
    out = subprocess.run([sys.executable, "-m", "fountain_sim.bench.scaling", "--child", *args], env=env,
                         capture_output=True, text=True, cwd=str(ROOT))
    if out.returncode != 0:
        raise RuntimeError(f"child {' '.join(args)} exited {out.returncode}: {out.stderr.strip()[-400:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def over_rounds(runs: list[dict]) -> dict:
    """One size's rounds as one row: the median of their median ms/step (and of their stage medians),
    the fastest step of any, the largest peak RSS; the rounds' medians in ``rounds_ms``."""
    medians = [r["ms_per_step"] for r in runs]
    middle = middle_round(runs, "ms_per_step")
    row = dict(middle)
    row["ms_per_step"] = float(np.median(medians))
    row["ms_min"] = min(r["ms_min"] for r in runs)
    row["peak_rss_mb"] = max(r["peak_rss_mb"] for r in runs)
    row["stage_ms"] = {k: float(np.median([r["stage_ms"].get(k, 0.0) for r in runs])) for k in middle["stage_ms"]}
    row["rounds_ms"] = medians
    return row


def fit_exponent(particles, ms) -> float:
    """Slope of log(ms/step) against log(particles), least squares."""
    if len(particles) < 2:
        return math.nan
    return float(np.polyfit(np.log(particles), np.log(ms), 1)[0])


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fountain_bench scaling", description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(DEFAULT_SIZES), help="fluid particles (about)")
    parser.add_argument("--solver", default="wcsph", choices=("wcsph", "dfsph"))
    parser.add_argument("--steps", type=int, default=20, help="timed steps per size (median printed)")
    parser.add_argument("--warmup", type=int, default=3, help="untimed steps first")
    parser.add_argument("--rounds", type=at_least_one, default=None,
                        help="times each size is measured, the sizes in turn (its median over them is fitted; "
                             "default 3, with --quick 1)")
    parser.add_argument("--threads", type=at_least_one, default=2)
    parser.add_argument("--memory-seconds", type=float, default=1.5, help="simulated seconds of the memory window")
    parser.add_argument("--quick", action="store_true", help="two tiny sizes, 3 steps, a short memory window")
    parser.add_argument("--readme", action="store_true", help="write the results into README.md's speed section")
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:
        kind, *rest = args.child
        if kind == "size":
            n_side, solver, steps, warmup, threads = rest
            result = one_size(int(n_side), solver, int(steps), int(warmup), int(threads))
        else:
            warm_s, window_s, threads = rest
            result = memory_run(float(warm_s), float(window_s), int(threads))
        print(json.dumps(result))
        return 0
    if args.quick:
        args.sizes, args.steps, args.warmup, args.memory_seconds = [1000, 3000], 3, 1, 0.25
    if args.rounds is None:
        args.rounds = 1 if args.quick else 3
    warm_s = 0.1 if args.quick else 1.0
    print(f"fountain_bench scaling: {args.solver}, peer dam break rescaled, {threads_text(args.threads)}; {load_line()}")
    head = (f"{'fluid':>8} {'boundary':>8} {'ms/step':>8} {'min ms':>8} {'us/particle':>11} {'iters':>5} "
            f"{'peak MiB':>8}  stages ms (median)")
    print(head)
    runs: list[list[dict]] = [[] for _ in args.sizes]
    for round_ in range(args.rounds):
        for k, size in enumerate(args.sizes):
            n_side = max(4, round(size ** (1.0 / 3.0)))
            r = _child(["size", str(n_side), args.solver, str(args.steps), str(args.warmup), str(args.threads)])
            runs[k].append(r)
            if args.rounds > 1:
                print(f"  round {round_ + 1}/{args.rounds}: {r['fluid']} fluid particles {r['ms_per_step']:.1f} ms/step")
    rows = [over_rounds(rs) for rs in runs]
    for r in rows:
        stages = ", ".join(f"{k} {v:.1f}" for k, v in r["stage_ms"].items() if v >= 0.05)
        print(f"{r['fluid']:>8} {r['boundary']:>8} {r['ms_per_step']:>8.1f} {r['ms_min']:>8.1f} "
              f"{1e3 * r['ms_per_step'] / r['fluid']:>11.2f} "
              f"{r['iterations']:>5.1f} {r['peak_rss_mb']:>8.0f}  {stages}")
    exponent = fit_exponent([r["fluid"] for r in rows], [r["ms_per_step"] for r in rows])
    biggest = max(rows, key=lambda r: r["fluid"])
    with_walls = fit_exponent([r["fluid"] + r["boundary"] for r in rows], [r["ms_per_step"] for r in rows])
    of_min = fit_exponent([r["fluid"] for r in rows], [r["ms_min"] for r in rows])
    print(f"fitted exponent: ms/step ~ N^{exponent:.3f} over {rows[0]['fluid']}..{biggest['fluid']} fluid particles "
          f"(fastest step of each size: N^{of_min:.3f}, less disturbed by other load; median against fluid + "
          f"boundary particles: ^{with_walls:.3f}, walls grow as N^(2/3))")
    print(f"peak RSS at {biggest['fluid']} particles: {biggest['peak_rss_mb']:.0f} MiB "
          f"(resident after warm-up {biggest['rss_warm_mb']:.0f}, after the timed steps {biggest['rss_end_mb']:.0f})")
    mem = _child(["memory", str(warm_s), str(args.memory_seconds), str(args.threads)])
    s = mem["samples_mb"]
    steady = (f"memory: fountain (lifetime 0.5 s), resident after {warm_s:g} s {s[0]:.1f} MiB, then every 0.25 s: "
              f"{' '.join(f'{x:.1f}' for x in s[1:])} MiB (growth {s[-1] - s[0]:+.1f} MiB over {args.memory_seconds:g} s "
              f"while {mem['recycled_in_window']} particles were recycled; {mem['alive']} alive)")
    print(steady)
    print(f"after the runs: {load_line()}")
    if args.readme:
        cmd = ("fountain_bench scaling " + " ".join(argv)).strip()
        lines = [f"**Growth and memory** (`{cmd}`; {args.solver}, {threads_text(args.threads)}, "
                 f"{args.rounds} round{'s' if args.rounds > 1 else ''}; "
                 f"{load_line(' at the end')}):", "",
                 "| fluid particles | boundary particles | ms/step (median over rounds) | each round's median ms | "
                 "fastest step ms | µs/particle-step | peak RSS MiB |", "|---|---|---|---|---|---|---|"]
        lines += [f"| {r['fluid']} | {r['boundary']} | {r['ms_per_step']:.1f} | "
                  f"{joined(r['rounds_ms'], 1)} | {r['ms_min']:.1f} | "
                  f"{1e3 * r['ms_per_step'] / r['fluid']:.2f} | {r['peak_rss_mb']:.0f} |" for r in rows]
        lines += ["", f"- fitted exponent: ms/step ~ N^{exponent:.3f} in fluid particles (fastest steps: "
                  f"N^{of_min:.3f}; median against fluid + boundary: ^{with_walls:.3f})",
                  f"- peak RSS at {biggest['fluid']} particles: {biggest['peak_rss_mb']:.0f} MiB", f"- {steady}"]
        update_readme("scaling", lines)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
