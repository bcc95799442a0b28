"""The closing-speed pass (``simulation._closing_speed``) against four other forms, on one state of the
DFSPH fountain at CFL 0.8 with closing speeds (docs/speed.md, *Twenty-sixth session*). None was kept.

    python docs/experiments/closing_variants.py

Each form returns the same speed; the best of five repeats of 300 calls at 1 and 2 threads:
- ``offsets``: the neighbours from DFSPH's pair rows' int16 offsets (j = i + offset, the rows the
  solves read just before) instead of the lists;
- ``interleaved``: 64 blocks of every 64th particle, as ``_unseen_step`` takes them;
- ``all entries``: every row entry, without the j > i branch (each pair from both its rows);
- ``ratio``: the largest c^2 / r^2 of a row kept as a fraction, compared by cross products, with one
  division a particle instead of one a pair.
"""
from __future__ import annotations

import math
import timeit

import numba
import numpy as np
from numba import njit, prange
from states import fountain

from fountain_sim.sph.kernels import FASTMATH, slot
from fountain_sim.sph.simulation import _closing_speed


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _wall_part(i, xi, yi, zi, ui, vi, wi, bpos, wnbr, wall_count, row):
    for k in range(wall_count[i]):
        b = slot(wnbr[i, k])
        d0, d1, d2 = xi - bpos[b, 0], yi - bpos[b, 1], zi - bpos[b, 2]
        closing = min(ui * d0 + vi * d1 + wi * d2, 0.0)
        row = max(row, closing * closing / max(d0 * d0 + d1 * d1 + d2 * d2, 1e-300))
    return row


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _pair(pos, vel, u, xi, yi, zi, ui, vi, wi, row):
    d0, d1, d2 = xi - pos[u, 0], yi - pos[u, 1], zi - pos[u, 2]
    closing = min((ui - vel[u, 0]) * d0 + (vi - vel[u, 1]) * d1 + (wi - vel[u, 2]) * d2, 0.0)
    return max(row, closing * closing / max(d0 * d0 + d1 * d1 + d2 * d2, 1e-300))


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def offsets(pos, vel, n, offset, count, bpos, wnbr, wall_count):
    best = 0.0
    for i in prange(n):
        xi, yi, zi, ui, vi, wi = pos[i, 0], pos[i, 1], pos[i, 2], vel[i, 0], vel[i, 1], vel[i, 2]
        row = 0.0
        for k in range(count[i]):
            o = offset[i, k]
            if o < 0:
                continue
            row = _pair(pos, vel, slot(i + o), xi, yi, zi, ui, vi, wi, row)
        best = max(best, _wall_part(i, xi, yi, zi, ui, vi, wi, bpos, wnbr, wall_count, row))
    return math.sqrt(best)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def interleaved(pos, vel, n, nbr, count, bpos, wnbr, wall_count):
    bests = np.zeros(64)
    for q in prange(64):
        best = 0.0
        for i in range(q, n, 64):
            xi, yi, zi, ui, vi, wi = pos[i, 0], pos[i, 1], pos[i, 2], vel[i, 0], vel[i, 1], vel[i, 2]
            row = 0.0
            for k in range(count[i]):
                j = nbr[i, k]
                if j < i:
                    continue
                row = _pair(pos, vel, slot(j), xi, yi, zi, ui, vi, wi, row)
            best = max(best, _wall_part(i, xi, yi, zi, ui, vi, wi, bpos, wnbr, wall_count, row))
        bests[q] = best
    return math.sqrt(bests.max())


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def all_entries(pos, vel, n, nbr, count, bpos, wnbr, wall_count):
    best = 0.0
    for i in prange(n):
        xi, yi, zi, ui, vi, wi = pos[i, 0], pos[i, 1], pos[i, 2], vel[i, 0], vel[i, 1], vel[i, 2]
        row = 0.0
        for k in range(count[i]):
            row = _pair(pos, vel, slot(nbr[i, k]), xi, yi, zi, ui, vi, wi, row)
        best = max(best, _wall_part(i, xi, yi, zi, ui, vi, wi, bpos, wnbr, wall_count, row))
    return math.sqrt(best)


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def ratio(pos, vel, n, nbr, count, bpos, wnbr, wall_count):
    bests = np.zeros(max(n, 1))
    for i in prange(n):
        xi, yi, zi, ui, vi, wi = pos[i, 0], pos[i, 1], pos[i, 2], vel[i, 0], vel[i, 1], vel[i, 2]
        num, den = 0.0, 1.0
        for k in range(count[i] + wall_count[i]):
            if k < count[i]:
                j = nbr[i, k]
                if j < i:
                    continue
                u = slot(j)
                d0, d1, d2 = xi - pos[u, 0], yi - pos[u, 1], zi - pos[u, 2]
                closing = min((ui - vel[u, 0]) * d0 + (vi - vel[u, 1]) * d1 + (wi - vel[u, 2]) * d2, 0.0)
            else:
                b = slot(wnbr[i, k - count[i]])
                d0, d1, d2 = xi - bpos[b, 0], yi - bpos[b, 1], zi - bpos[b, 2]
                closing = min(ui * d0 + vi * d1 + wi * d2, 0.0)
            c2, r2 = closing * closing, max(d0 * d0 + d1 * d1 + d2 * d2, 1e-300)
            better = c2 * den > num * r2
            num, den = (c2, r2) if better else (num, den)
        bests[i] = num / den
    return math.sqrt(bests[:n].max()) if n else 0.0


def main() -> None:
    sim = fountain()
    sim.set("time.cfl", 0.8)
    sim.set("time.dt_max", 0.004)
    for _ in range(30):
        sim.step()
    sim.update_neighbours()
    sim.compute_density()
    sim.solver._buffers()
    sim.solver.pairs.update(sim)
    a, n, nl, w = sim.pool.arrays, sim.pool.n, sim.neighbours, sim.walls
    lists = (a["position"], a["velocity"], n, nl.nbr, nl.count, w.position, nl.wall_nbr, nl.wall_count)
    rows = (a["position"], a["velocity"], n, sim.solver.pairs.index, nl.count, w.position, nl.wall_nbr, nl.wall_count)
    forms = (("as committed", _closing_speed, lists), ("offsets", offsets, rows), ("interleaved", interleaved, lists),
             ("all entries", all_entries, lists), ("ratio", ratio, lists))
    for threads in (1, 2):
        numba.set_num_threads(threads)
        for name, fn, args in forms:
            best = min(timeit.repeat(lambda: fn(*args), number=300, repeat=5)) / 300
            print(f"{threads} thread(s)  {name:13s} {1e6 * best:6.1f} us  ({fn(*args):.6f} m/s)")


if __name__ == "__main__":
    main()
