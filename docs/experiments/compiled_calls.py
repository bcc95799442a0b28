"""How much of a fountain step is compiled calls and how much the Python and numpy around them
(docs/speed.md, *Twenty-third session*).

    python docs/experiments/compiled_calls.py --threads 2 --particles 8
    python docs/experiments/compiled_calls.py --threads 2 --particles 0

Wraps every numba function of the engine's modules in a timer (about half a microsecond a call), runs
the DFSPH fountain with closing speeds and prints the step's mean wall time, the time inside compiled
calls, the rest (Python, numpy, the wrappers), and each compiled function's time and calls a step.
``--particles K`` keeps K of the fountain's basin particles with the emitter off and lets steps of any
size use every thread (``simulation.TBB_PARALLEL_MIN`` set to 0): the fixed part of a step. 0: the
fountain after one lifetime (``states.fountain``). ``--peer SECONDS``: the peer dam break after that
many simulated seconds instead (``states.peer_at``; twenty-eighth session: each call at 1 and at 2
threads, ``--steps 40``).

    python docs/experiments/compiled_calls.py --threads 1 --peer 0.4 --steps 40
"""
from __future__ import annotations

import argparse
import importlib
import time

import numba
import numpy as np

MODULES = ("boundary", "density", "effects", "emitters", "grid", "guard", "pairs", "simulation",
           "solvers.dfsph", "state")


def wrap(spent: dict, calls: dict) -> None:
    """Replace each module's numba functions (by every name they are bound to) with timed wrappers."""
    from numba.core.registry import CPUDispatcher

    wrapped = {}
    for name in MODULES:
        module = importlib.import_module(f"fountain_sim.sph.{name}")
        for attr, fn in list(vars(module).items()):
            if not isinstance(fn, CPUDispatcher):
                continue
            if id(fn) not in wrapped:
                key = f"{fn.py_func.__module__.rsplit('.', 1)[-1]}.{fn.py_func.__name__}"

                def timed(*args, _fn=fn, _key=key):
                    t0 = time.perf_counter()
                    out = _fn(*args)
                    spent[_key] = spent.get(_key, 0.0) + time.perf_counter() - t0
                    calls[_key] = calls.get(_key, 0) + 1
                    return out
                wrapped[id(fn)] = timed
            setattr(module, attr, wrapped[id(fn)])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--particles", type=int, default=0)
    ap.add_argument("--steps", type=int, default=600)
    ap.add_argument("--peer", type=float, default=None, help="the peer dam break after this many seconds")
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    spent, calls = {}, {}
    wrap(spent, calls)
    if args.peer is not None:
        import states

        sim = states.peer_at(args.peer)
    elif args.particles:
        import fountain_sim.sph.simulation as simulation
        from fountain_sim.bench.realtime import fountain_with
        from fountain_sim.sph import Scene, Simulation

        simulation.TBB_PARALLEL_MIN = 0
        scene = Scene.load(str(fountain_with(1500, "dfsph", None, "closing")[0]))
        sim = Simulation(scene.with_overrides({"emitter.rate": 0.0}))
        n = sim.pool.n
        sim.pool.remove_rows(np.ascontiguousarray(np.arange(n - 1, args.particles - 1, -1, dtype=np.int64)))
    else:
        import states

        sim = states.fountain()
    for _ in range(100):
        sim.step()
    spent.clear()
    calls.clear()
    t0 = time.perf_counter()
    for _ in range(args.steps):
        sim.step()
    total = 1e6 * (time.perf_counter() - t0) / args.steps
    compiled = 1e6 * sum(spent.values()) / args.steps
    print(f"{'the peer dam break' if args.peer is not None else 'the fountain'}, {sim.pool.n} particles, {args.threads} threads: {total:.0f} us a step, compiled calls "
          f"{compiled:.0f} us ({sum(calls.values()) / args.steps:.0f} a step), the rest {total - compiled:.0f} us")
    for key in sorted(spent, key=lambda k: -spent[k]):
        print(f"  {1e6 * spent[key] / args.steps:8.1f} us  {calls[key] / args.steps:5.2f} a step  {key}")


if __name__ == "__main__":
    main()
