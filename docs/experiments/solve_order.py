"""DFSPH's two Jacobi passes on the peer dam break with the particles in other orders
(docs/speed.md, *Sixteenth session*).

    python docs/experiments/solve_order.py --threads 1 [--at 0.3]

After ``--at`` simulated seconds the step's neighbour lists and pair rows are built as usual; then
every per-particle array and row is copied into each order (new slot q holds particle perm[q]), the
offsets j - i recomputed (int32 for all orders, so the rows are the same size), and the error pass
(``dfsph_errors``) and correction pass (``dfsph_correct``) timed on each copy: fastest of five rounds
of 40 passes. The orders: the grid's (cells of one support radius, z slowest, each cell by x), rows
of cells of h/2 and h/4 (the same key on finer cells), and Morton (Z-order) codes of cells of h and
h/2. The residual printed is the same for every order (the same sums, reordered).
"""
from __future__ import annotations

import argparse
import time

import numba
import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--at", type=float, default=0.3)
    args = ap.parse_args()
    numba.set_num_threads(args.threads)

    import fountain_sim.sph.solvers.dfsph as D
    from states import peer_rows_at

    sim = peer_rows_at(args.at)
    s = sim.solver
    c, nl, n, a = s.pairs, sim.neighbours, sim.pool.n, sim.pool.arrays
    D.dfsph_factors(n, c.fluid_sum, c.fluid_sq, c.wall_sum, s.factor)
    rho0, dt, h = sim.values["fluid.rest_density"], 2e-3, sim.support
    pos = a["position"][:n]
    count = nl.count[:n]
    filled = np.arange(c.index.shape[1])[None, :] < count[:, None]

    def permuted(perm):
        inv = np.empty(n, np.int64)
        inv[perm] = np.arange(n)
        j = np.arange(n)[:, None] + c.index[:n].astype(np.int64)
        offset = np.where(filled, inv[np.where(filled, j, 0)] - inv[:, None], 0)[perm].astype(np.int32)
        take = lambda x: np.ascontiguousarray(x[:n][perm])  # noqa: E731
        return {"index": np.ascontiguousarray(offset), "count": take(nl.count), "wcount": take(nl.wall_count),
                "fluid": take(c.fluid), "wall": take(c.wall), "wall_up": take(c.wall_up), "wall_sum": take(c.wall_sum),
                "wall_up_sum": take(c.wall_up_sum), "wall_up_min": take(c.wall_up_min), "vel": take(a["velocity"]),
                "density": take(a["density"]), "factor": take(s.factor), "ksum": take(s.kappa) * dt * dt}

    def timed(d, perm):
        k, partial = np.zeros(n), np.empty(D.RESIDUAL_BLOCKS)
        errors = (d["vel"].copy(), d["density"], n, d["index"], d["count"], d["wcount"], d["fluid"], c.unit,
                  d["wall_sum"], rho0, dt, False, d["factor"], d["ksum"].copy(), 1.0, k, partial)
        residual = D.dfsph_errors(*errors)
        correct = (n, d["index"], d["count"], d["wcount"], d["fluid"], c.unit, d["wall"], d["wall_up"], d["wall_sum"],
                   d["wall_up_sum"], d["wall_up_min"], d["ksum"].copy(), 0.01 * k, 1.0 / dt, dt * dt, d["vel"].copy())
        best = [1e9, 1e9]
        for _ in range(5):
            for which, (fn, fargs) in enumerate(((D.dfsph_errors, errors), (D.dfsph_correct, correct))):
                t0 = time.perf_counter()
                for _ in range(40):
                    fn(*fargs)
                best[which] = min(best[which], (time.perf_counter() - t0) / 40)
        mean_offset = float(np.abs(d["index"][filled[perm]]).mean())
        return residual, 1e3 * best[0], 1e3 * best[1], mean_offset

    def rows(q):
        ix = np.floor((pos - sim.grid.lo) * q / h).astype(np.int64)
        return np.lexsort((pos[:, 0], ix[:, 1], ix[:, 2]))

    def morton(q):
        ix = np.floor((pos - sim.grid.lo) * q / h).astype(np.int64)
        code = np.zeros(n, np.int64)
        for bit in range(12):
            for axis in range(3):
                code |= ((ix[:, axis] >> bit) & 1) << (3 * bit + axis)
        return np.lexsort((pos[:, 0], code))

    orders = {"grid (h)": np.arange(n), "rows of h/2": rows(2), "rows of h/4": rows(4), "Morton of h": morton(1),
              "Morton of h/2": morton(2)}
    print(f"peer dam break at {sim.time:.3f} s: {n} particles, {args.threads} thread(s); fastest pass of 5 x 40")
    for name, perm in orders.items():
        residual, t_err, t_cor, mean_offset = timed(permuted(perm), perm)
        print(f"  {name:14s} residual {residual:.6f}  error pass {t_err:.3f} ms  correction {t_cor:.3f} ms  "
              f"mean |j - i| {mean_offset:.0f}")


if __name__ == "__main__":
    main()
