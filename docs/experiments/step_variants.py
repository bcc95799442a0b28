"""Whole steps of the engine with one thing changed, in this process (docs/speed.md, *Sixteenth session*).

    python docs/experiments/step_variants.py reach --reach 2 [--threads 2] [--seconds 0.3]
    python docs/experiments/step_variants.py serial | plain [--threads 2]
    python docs/experiments/step_variants.py iterations [--threads 2] [--seconds 1.0] [--overrides JSON]
    python docs/experiments/step_variants.py emission [--threads 2]
    python docs/experiments/step_variants.py calls [--threads 2]
    python docs/experiments/step_variants.py parts [--threads 2]

- ``reach``: the peer dam break (DFSPH, ``fountain_bench peers``' settings) from the start with the grid's
  reach forced (``grid.choose_reach`` picks 1 for it: a mostly empty tank); steps, wall seconds per
  simulated second, ms per step and the stages.
- ``serial`` / ``plain``: the DFSPH fountain with closing speeds after one lifetime, 4 x 600 steps; in
  ``serial`` every small parallel kernel called from Python (all but the density pass, the pair fill,
  the solver passes, viscosity and the closing-speed pass) is replaced by the same function compiled
  without ``parallel``, which skips the parallel launch and the second thread's late join. Run the
  two in turn: the machine's drift between launches is as large as the effect.
- ``iterations``: over the peer case's ``--seconds``, how many steps took each number of iterations in
  the two solves, and the final errors against the tolerances (``--overrides``: scene settings).
- ``emission``: what the fountain's emission stage spends, per step, on retiring the expired particles
  (``retire_expired``, one compiled call since the twenty-fifth session) and the emitter, over 3,000 steps; and ``_expired`` alone, called right after a
  step, called again at once, and in a tight loop.
- ``calls``: the Python function calls (numba's dispatchers among them) a step of the fountain makes,
  counted by cProfile over 1,000 steps, and the ten most called.
- ``parts``: the fountain's step and its stages over 1,500 steps, with what the step does outside the
  stages (the guard's snapshot and checks, ``choose_dt`` and its closing-speed pass) and two parts of
  the grid stage (the sort and the pool's reorder), each timed where it is called (seventeenth session).
"""
from __future__ import annotations

import argparse
import json
import time

import numba
import numpy as np
from states import fountain, peer


def timed(spent: dict, key: str, fn):
    """``fn``, adding the seconds each call takes to ``spent[key]``."""
    def call(*a, **k):
        t0 = time.perf_counter()
        out = fn(*a, **k)
        spent[key] = spent.get(key, 0.0) + time.perf_counter() - t0
        return out
    return call


def reach(args) -> None:
    import fountain_sim.sph.simulation as simulation

    simulation.choose_reach = lambda *_: args.reach
    sim = peer()
    stages, steps, t0 = {}, 0, time.perf_counter()
    while sim.time < args.seconds:
        sim.step()
        steps += 1
        for k, v in sim.stage_s.items():
            stages[k] = stages.get(k, 0.0) + v
    wall = time.perf_counter() - t0
    print(f"reach {sim.grid.reach}: {steps} steps, {wall / sim.time:.2f} s per simulated s, {1e3 * wall / steps:.2f} ms "
          "a step;", ", ".join(f"{k} {1e3 * v / steps:.2f}" for k, v in stages.items()))


#: the kernels ``serial`` leaves parallel: the passes with real work per particle
WORK_KERNELS = {"dfsph_errors", "dfsph_correct", "dfsph_sweep", "_density_and_lists", "_fill", "_laplacian_viscosity",
                "_closing_speed", "_start_threads"}


def serial_kernels() -> list[str]:
    """Replace, in every engine module, each parallel njit function outside WORK_KERNELS by a serial
    compilation of the same Python function; returns their names."""
    from numba.core.registry import CPUDispatcher

    import fountain_sim.sph.boundary
    import fountain_sim.sph.density
    import fountain_sim.sph.effects
    import fountain_sim.sph.grid
    import fountain_sim.sph.guard
    import fountain_sim.sph.pairs
    import fountain_sim.sph.simulation
    import fountain_sim.sph.solvers.dfsph
    import fountain_sim.sph.state

    modules = (fountain_sim.sph.boundary, fountain_sim.sph.density, fountain_sim.sph.effects, fountain_sim.sph.grid,
               fountain_sim.sph.guard, fountain_sim.sph.pairs, fountain_sim.sph.simulation,
               fountain_sim.sph.solvers.dfsph, fountain_sim.sph.state)
    replaced = []
    for module in modules:
        for name, fn in list(vars(module).items()):
            if isinstance(fn, CPUDispatcher) and fn.targetoptions.get("parallel") and name not in WORK_KERNELS:
                options = {k: v for k, v in fn.targetoptions.items() if k not in ("parallel", "cache")}
                setattr(module, name, numba.njit(**options)(fn.py_func))
                replaced.append(f"{module.__name__.rsplit('.', 1)[-1]}.{name}")
    return replaced


def steps_timed(args) -> None:
    replaced = serial_kernels() if args.mode == "serial" else []
    print(f"{args.mode}: {len(replaced)} kernels compiled serially" + (f" ({', '.join(replaced)})" if replaced else ""))
    sim = fountain()
    for _ in range(50):
        sim.step()
    for _ in range(4):
        t0, s0 = time.perf_counter(), sim.time
        for _ in range(600):
            sim.step()
        wall = time.perf_counter() - t0
        print(f"  {1e3 * wall / 600:.3f} ms a step, {(sim.time - s0) / wall:.3f} x real time")


def iterations(args) -> None:
    from fountain_sim.bench.peers import DFSPH_TOLERANCE

    overrides = json.loads(args.overrides) if args.overrides else {}
    sim = peer(overrides)
    v = sim.values
    density, divergence, errors, compression = [], [], [], []
    while sim.time < args.seconds:
        sim.step()
        s = sim.solver
        density.append(s.iterations)
        divergence.append(s.divergence_iterations)
        errors.append((s.density_error / v["dfsph.density_tolerance"], s.divergence_error / v["dfsph.divergence_tolerance"]))
        compression.append(sim.stats()["density_error_mean"])
    e = np.asarray(errors)
    quantiles = (0.1, 0.5, 0.9, 1.0)
    print(f"peer case over {sim.time:.3f} s {overrides or ''} (tolerances {DFSPH_TOLERANCE}): {len(density)} steps, "
          f"mean compression {100 * np.mean(compression):.4f} %")
    for label, its, col in (("constant density", density, 0), ("divergence", divergence, 1)):
        hist = {k: int(c) for k, c in enumerate(np.bincount(its)) if c}
        print(f"  {label}: steps by iterations {hist}; final error / tolerance at quantiles {quantiles}: "
              + " ".join(f"{q:.2f}" for q in np.quantile(e[:, col], quantiles)))


def emission(args) -> None:
    import fountain_sim.sph.state as state

    sim = fountain()
    for _ in range(50):
        sim.step()
    pool, emitter = sim.pool, sim.emitter
    spent = {"retire_expired": 0.0, "emitter": 0.0, "stage": 0.0}
    pool.retire_expired = timed(spent, "retire_expired", pool.retire_expired)
    emitter.emit = timed(spent, "emitter", emitter.emit)
    steps, placed = 3000, sim.emitted
    for _ in range(steps):
        sim.step()
        spent["stage"] += sim.stage_s["emission"]
    print(f"emission stage per step (us), {steps} steps, {(sim.emitted - placed) / steps:.3f} particles placed a step: "
          + ", ".join(f"{k} {1e6 * v / steps:.1f}" for k, v in spent.items()))
    a, rows = pool.arrays, pool._removal
    after, again, loop = 0.0, 0.0, 0.0
    for _ in range(1000):
        sim.step()
        t0 = time.perf_counter()
        state._expired(a["age"], a["kind"], pool.n, 1e9, rows)
        t1 = time.perf_counter()
        state._expired(a["age"], a["kind"], pool.n, 1e9, rows)
        after, again = after + t1 - t0, again + time.perf_counter() - t1
    t0 = time.perf_counter()
    for _ in range(10000):
        state._expired(a["age"], a["kind"], pool.n, 1e9, rows)
    loop = (time.perf_counter() - t0) / 10
    print(f"state._expired over {pool.n} particles (us): right after a step {1e3 * after:.2f}, "
          f"again at once {1e3 * again:.2f}, in a tight loop {1e3 * loop:.2f}")


def calls(args) -> None:
    import cProfile
    import pstats

    sim = fountain()
    for _ in range(50):
        sim.step()
    profile = cProfile.Profile()
    profile.enable()
    for _ in range(1000):
        sim.step()
    profile.disable()
    stats = pstats.Stats(profile)
    print(f"the fountain ({sim.pool.n} particles): {stats.total_calls / 1000:.0f} Python calls a step; most called:")
    top = sorted(stats.stats.items(), key=lambda kv: -kv[1][1])[:10]
    for (path, line, name), (_, ncalls, *_rest) in top:
        print(f"  {ncalls / 1000:5.1f} a step  {name} ({path.rsplit('/', 1)[-1]}:{line})")


def parts(args) -> None:
    import fountain_sim.sph.guard as guard
    import fountain_sim.sph.simulation as simulation

    sim = fountain()
    spent: dict[str, float] = {}
    sim.grid.sort = timed(spent, "grid: sort", sim.grid.sort)
    sim.pool.reorder = timed(spent, "grid: pool reorder", sim.pool.reorder)
    sim.guard.problem = timed(spent, "outside: guard checks", sim.guard.problem)
    guard.Snapshot.save = timed(spent, "outside: guard snapshot", guard.Snapshot.save)
    sim.choose_dt = timed(spent, "outside: choose_dt", sim.choose_dt)
    simulation._closing_speed = timed(spent, "outside: choose_dt's closing speeds", simulation._closing_speed)
    steps, stages = 1500, {}
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
        for k, v in sim.stage_s.items():
            stages[k] = stages.get(k, 0.0) + v
    wall = time.perf_counter() - t0
    print(f"the fountain ({sim.pool.n} particles, {args.threads} threads): {1e3 * wall / steps:.3f} ms a step, "
          f"its stages {1e3 * sum(stages.values()) / steps:.3f}; us a step:")
    for k, v in {**stages, **spent}.items():
        print(f"  {k:38s} {1e6 * v / steps:7.1f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mode", choices=("reach", "serial", "plain", "iterations", "emission", "calls", "parts"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reach", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=None)
    ap.add_argument("--overrides", default="")
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    if args.mode == "reach":
        args.seconds = args.seconds or 0.3
        reach(args)
    elif args.mode == "iterations":
        args.seconds = args.seconds or 1.0
        iterations(args)
    elif args.mode == "emission":
        emission(args)
    elif args.mode == "calls":
        calls(args)
    elif args.mode == "parts":
        parts(args)
    else:
        steps_timed(args)


if __name__ == "__main__":
    main()
