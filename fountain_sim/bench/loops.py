"""``fountain_bench loops``: what one parallel loop costs on numba's threading layer, at 1 and 2 threads.

A step of a small scene is 30-40 parallel loops of 20-60 us each (the 1,928-particle fountain's
DFSPH passes take about 50 us on one thread), so what a second thread buys there is set by how late
the second worker joins each loop, not by the work. This times a synthetic loop (``_work``: 2,000
elements, ``reps`` square roots each) of about 0, 18, 70 and 275 us on one thread, called back to
back from compiled code as the solvers call theirs, and prints per size the time at 1 and at 2
threads, the speed-up, the second thread's overhead, t2 - t1 / 2 (what a loop loses against an
even split), and the same loop compiled serially (what a light loop's kernel runs below
``kernels.LIGHT_PARALLEL_MIN`` elements: ``--elements`` sets the size). Run it as it is (numba's TBB layer, installed with fountain_sim) or on OpenMP to compare,
e.g. ``NUMBA_THREADING_LAYER=omp OMP_WAIT_POLICY=ACTIVE fountain_bench loops`` (spinning workers; the
default there is PASSIVE, fountain_sim/__init__.py). Numbers are printed, never asserted.
"""
from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np
from numba import njit, prange

from fountain_sim.bench.peers import cpu_text

#: square roots per element of the four loop sizes (about 0, 18, 70 and 275 us at 1 thread here)
REPS = (0, 5, 20, 80)


@njit(cache=True, parallel=True)
def _work(a, reps):
    for i in prange(a.shape[0]):
        s = 0.0
        for r in range(reps):
            s += np.sqrt(a[i] + r)
        a[i] = 1.0 + s * 1e-12


@njit(cache=True)
def _serial_work(a, reps):
    """``_work`` run serially: the branch a light loop's kernel takes below ``kernels.LIGHT_PARALLEL_MIN``."""
    for i in range(a.shape[0]):
        s = 0.0
        for r in range(reps):
            s += np.sqrt(a[i] + r)
        a[i] = 1.0 + s * 1e-12


@njit(cache=True)
def _calls(a, reps, calls):
    """``calls`` loops back to back, as ``dfsph._jacobi`` calls its passes (no interpreter between)."""
    for _ in range(calls):
        _work(a, reps)


@njit(cache=True)
def _serial_calls(a, reps, calls):
    for _ in range(calls):
        _serial_work(a, reps)


def per_loop_us(a: np.ndarray, reps: int, calls: int, rounds: int, serial: bool = False) -> float:
    """The fastest of ``rounds`` mean times of one loop [us] (``serial``: of ``_serial_work``)."""
    run = _serial_calls if serial else _calls
    run(a, reps, 10)
    best = float("inf")
    for _ in range(rounds):
        t0 = time.perf_counter()
        run(a, reps, calls)
        best = min(best, (time.perf_counter() - t0) / calls)
    return 1e6 * best


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="fountain_bench loops", description=__doc__.split("\n\n")[0])
    p.add_argument("--calls", type=int, default=2000, help="loops timed back to back per round")
    p.add_argument("--rounds", type=int, default=3, help="rounds per size and thread count (the fastest is kept)")
    p.add_argument("--elements", type=int, default=2000, help="elements of the loop")
    args = p.parse_args(argv)
    a = np.ones(args.elements)
    most = numba.get_num_threads()
    threads = [t for t in (1, 2) if t <= most]
    rows = []
    for reps in REPS:
        times = {}
        for t in threads:
            numba.set_num_threads(t)
            times[t] = per_loop_us(a, reps, args.calls, args.rounds)
        times["serial"] = per_loop_us(a, reps, args.calls, args.rounds, serial=True)
        rows.append((reps, times))
    numba.set_num_threads(most)
    load = os.getloadavg()
    policy = os.environ.get("OMP_WAIT_POLICY", "")
    print(f"fountain_bench loops: {args.elements} elements, {args.calls} loops back to back, fastest of "
          f"{args.rounds} rounds; numba threading layer {numba.threading_layer()}"
          + (f", OMP_WAIT_POLICY={policy}" if numba.threading_layer() == "omp" else "")
          + f"; load average {load[0]:.2f} (1 min) on {cpu_text()}")
    print(f"{'sqrt/element':>12} {'1 thread us':>11} {'2 threads us':>12} {'speed-up':>8} {'overhead us':>11} "
          f"{'serial us':>9}")
    for reps, times in rows:
        one, serial = times[1], times["serial"]
        if 2 in times:
            two = times[2]
            print(f"{reps:>12} {one:>11.2f} {two:>12.2f} {one / two:>8.2f} {two - one / 2:>11.2f} {serial:>9.2f}")
        else:
            print(f"{reps:>12} {one:>11.2f} {'-':>12} {'-':>8} {'-':>11} {serial:>9.2f}")
    return 0
