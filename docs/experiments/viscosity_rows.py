"""DFSPH's viscosity on the peer dam break: the effect's own pass over the neighbour lists (as the engine
ran it before the twentieth session) against the pass over weights m_j / rho_j lap W_ij that the pair
fill stores (as it runs now; docs/speed.md, *Twentieth session*).

    python docs/experiments/viscosity_rows.py [--threads 2] [--at 0.3] [--rounds 5]

After ``--at`` simulated seconds the step's lists and rows are built as usual. Each round times, in
turn, ten calls each of: the engine's fill without the weights (``fill``) and with them (``fill +
weights``), the effect's pass over the lists (``lists``: ``effects._laplacian_viscosity``) and the pass
over the weights (``rows``: ``effects.viscosity_from_rows``). Printed: each one's fastest round (ms a
call), and the largest difference of the two viscous accelerations.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from states import peer_rows_at  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--at", type=float, default=0.3)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    from fountain_sim.sph.effects import _laplacian_viscosity, viscosity_from_rows

    sim = peer_rows_at(args.at)
    a, nl, c, n = sim.pool.arrays, sim.neighbours, sim.solver.pairs, sim.pool.n
    nu = sim.values["fluid.viscosity"]
    c.update(sim, viscous=True)
    weights = c.viscous
    acc_lists = np.zeros((n, 3))
    acc_rows = np.zeros((n, 3))
    variants = {
        "fill": lambda: c.update(sim),
        "fill + weights": lambda: c.update(sim, viscous=True),
        "lists": lambda: _laplacian_viscosity(a["position"], a["velocity"], a["mass"], a["density"], n, nl.nbr,
                                              nl.count, sim.support, nu, acc_lists),
        "rows": lambda: viscosity_from_rows(a["velocity"], n, c.index, nl.count, weights, nu, acc_rows),
    }
    for fn in variants.values():  # compile
        fn()
    c.update(sim, viscous=True)
    acc_lists[:] = 0.0
    acc_rows[:] = 0.0
    variants["lists"]()
    variants["rows"]()
    print(f"{n} particles at t = {sim.time:.3f} s, {args.threads} threads; viscous |a| up to "
          f"{np.abs(acc_lists).max():.4g} m/s^2, rows against lists: largest difference "
          f"{np.abs(acc_rows - acc_lists).max():.3g} m/s^2")
    best = {}
    for _ in range(args.rounds):
        for name, fn in variants.items():
            t0 = time.perf_counter()
            for _ in range(10):
                fn()
            best[name] = min(best.get(name, math.inf), (time.perf_counter() - t0) / 10)
    print("; ".join(f"{k} {v * 1e3:.3f} ms" for k, v in best.items()))


if __name__ == "__main__":
    main()
