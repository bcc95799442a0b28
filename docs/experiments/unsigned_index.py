"""DFSPH's error pass with the neighbour index signed and unsigned (docs/speed.md, *Twenty-first session*).

    python docs/experiments/unsigned_index.py [--threads 1] [--rounds 6] [--at 0.3]

After ``--at`` simulated seconds of the peer dam break the step's lists and pair rows are built as
usual; then the sum sum_k V_j grad W_ij . (v_i - v_j) of ``dfsph_errors`` over every row is timed in
three forms, all in turn in each round (this machine's speed drifts within minutes), and each form's
fastest round printed (a round: ten calls):

- ``signed``: j = i + offset[i, k] as the engine had it until the twenty-first session. numba indexes
  through a signed integer with a wraparound for negative values (a sign test, a mask and an add
  before each load of v_j), which LLVM cannot drop for an index read from memory;
- ``unsigned``: the same with j as an unsigned integer (``kernels.slot``, as the engine has it now):
  no wraparound;
- ``flat``: unsigned, and the velocities read from a flat view (3 j + c) instead of rows.

All three give the same sums to the bit (printed).
"""
from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from numba import njit, prange
from states import peer_rows_at

from fountain_sim.sph.kernels import FASTMATH


@njit(parallel=True, fastmath=FASTMATH)
def signed(vel, n, offset, count, fluid, out):
    for i in prange(n):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        s = 0.0
        for k in range(count[i]):
            j = i + offset[i, k]
            s += fluid[i, 0, k] * (vx - vel[j, 0]) + fluid[i, 1, k] * (vy - vel[j, 1]) + fluid[i, 2, k] * (vz - vel[j, 2])
        out[i] = s


@njit(parallel=True, fastmath=FASTMATH)
def unsigned(vel, n, offset, count, fluid, out):
    for i in prange(n):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        s = 0.0
        for k in range(count[i]):
            j = np.uint64(i + offset[i, k])
            s += fluid[i, 0, k] * (vx - vel[j, 0]) + fluid[i, 1, k] * (vy - vel[j, 1]) + fluid[i, 2, k] * (vz - vel[j, 2])
        out[i] = s


@njit(parallel=True, fastmath=FASTMATH)
def flat(vel, n, offset, count, fluid, out):
    v = vel.reshape(vel.shape[0] * 3)
    for i in prange(n):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        s = 0.0
        for k in range(count[i]):
            j = np.uint64(3 * (i + offset[i, k]))
            s += fluid[i, 0, k] * (vx - v[j]) + fluid[i, 1, k] * (vy - v[j + np.uint64(1)]) + \
                fluid[i, 2, k] * (vz - v[j + np.uint64(2)])
        out[i] = s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--at", type=float, default=0.3, help="simulated seconds of the peer case first")
    args = parser.parse_args()
    numba.set_num_threads(args.threads)
    sim = peer_rows_at(args.at)
    rows, lists, n = sim.solver.pairs, sim.neighbours, sim.pool.n
    vel = sim.pool.arrays["velocity"]
    forms = (("signed", signed), ("unsigned", unsigned), ("flat", flat))
    sums = {}
    for name, fn in forms:
        sums[name] = np.zeros(n)
        fn(vel, n, rows.index, lists.count, rows.fluid, sums[name])
    same = all(np.array_equal(sums[name], sums["signed"]) for name in sums)
    entries = int(lists.count[:n].sum())
    print(f"peer case at {sim.time:.3f} s, {n} particles, {entries} entries, {args.threads} thread(s); "
          f"the three sums the same to the bit: {same}")
    out = np.zeros(n)
    best = {name: [] for name, _ in forms}
    for _ in range(args.rounds):
        for name, fn in forms:
            times = []
            for _ in range(10):
                t0 = time.perf_counter()
                fn(vel, n, rows.index, lists.count, rows.fluid, out)
                times.append(time.perf_counter() - t0)
            best[name].append(min(times))
    for name, times in best.items():
        print(f"  {name}: " + " ".join(f"{1e3 * t:.2f}" for t in times) +
              f" ms a pass (fastest {1e3 * min(times):.2f}, {1e9 * min(times) / entries:.2f} ns an entry)")


if __name__ == "__main__":
    main()
