"""The density pass in cell-major order against the engine's (docs/speed.md, *Twenty-first session*).

    python docs/experiments/cell_major_density.py

On one thread (the engine's pass as one slab), on the peer dam break at 0.3 and 0.8 s and the DFSPH
fountain after one lifetime: the engine's pass (each particle walks its rows, each row cut at the
reach left in x), against a pass that walks each occupied cell's particles row by row, so the rows'
spans are looked up once a cell instead of once a particle, testing every candidate of a row (no x
window), and the same with each particle's rows culled by their gap as the engine culls them. Prints
the largest density difference and whether the neighbour counts agree, then five rounds of each
(fastest of five calls a round).
"""
import math
import sys
import time

import numba
import numpy as np
from numba import njit
numba.set_num_threads(1)
from fountain_sim.sph.grid import row_span, slab_gap
from fountain_sim.sph.kernels import FASTMATH, kernel_w, slot

CH = 64

@njit(fastmath=FASTMATH, inline="always")
def _hits(p, s, e, xi, yi, zi, h2, found, found_r2):
    stop = min(e, s + CH)
    m = 0
    for j in range(s, stop):
        u = slot(j)
        d0 = xi - p[u, 0]; d1 = yi - p[u, 1]; d2 = zi - p[u, 2]
        r2 = d0 * d0 + d1 * d1 + d2 * d2
        found[m] = j; found_r2[m] = r2
        m += 1 if r2 < h2 else 0
    return m, stop

@njit(fastmath=FASTMATH)
def cell_major(pos, mass, n, cell, span, dims, h, kind, bpos, bpsi, bspan, nbr, nbr_count, wnbr, wnbr_count, out, xwin, lo, cell_size):
    self_w = kernel_w(0.0, h, kind)
    for i in range(n):
        nbr_count[i] = 0
        wnbr_count[i] = 0
        out[i] = mass[i] * self_w
    width = nbr.shape[1]; wwidth = wnbr.shape[1]
    h2 = h * h
    plane = dims[0] * dims[1]
    has_walls = bpos.shape[0] > 0
    found = np.empty(CH, dtype=np.int64); found_r2 = np.empty(CH)
    a = 0
    while a < n:
        c = cell[a]
        b = a + 1
        while b < n and cell[b] == c:
            b += 1
        cx = c % dims[0]; cy = (c // dims[0]) % dims[1]; cz = c // plane
        for dz in range(-1, 2):
            z = cz + dz
            if z < 0 or z >= dims[2]:
                continue
            for dy in range(-1, 2):
                y = cy + dy
                if y < 0 or y >= dims[1]:
                    continue
                forward = dz > 0 or (dz == 0 and dy >= 0)
                own = dz == 0 and dy == 0
                if forward:
                    s0, e = row_span(span, dims, cx, y, z, 1)
                    if s0 < e:
                        for i in range(a, b):
                            xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
                            mi = mass[i]
                            rho = 0.0
                            k = nbr_count[i]
                            s = i + 1 if own else s0
                            if xwin:
                                gz = slab_gap(zi, z, lo[2], cell_size, dims[2]); gy = slab_gap(yi, y, lo[1], cell_size, dims[1])
                                if gy * gy + gz * gz >= h2:
                                    continue
                            while s < e:
                                m, s = _hits(pos, s, e, xi, yi, zi, h2, found, found_r2)
                                for q in range(m):
                                    j = found[q]
                                    u = slot(j)
                                    w = kernel_w(math.sqrt(found_r2[q]), h, kind)
                                    rho += mass[u] * w
                                    out[u] += mi * w
                                    if k < width:
                                        nbr[i, slot(k)] = j
                                    k += 1
                                    kj = nbr_count[u]
                                    if kj < width:
                                        nbr[u, slot(kj)] = i
                                    nbr_count[u] = kj + 1
                            nbr_count[i] = k
                            out[i] += rho
                if has_walls:
                    s0, e = row_span(bspan, dims, cx, y, z, 1)
                    if s0 < e:
                        for i in range(a, b):
                            xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
                            if xwin:
                                gz = slab_gap(zi, z, lo[2], cell_size, dims[2]); gy = slab_gap(yi, y, lo[1], cell_size, dims[1])
                                if gy * gy + gz * gz >= h2:
                                    continue
                            rho = 0.0
                            kw = wnbr_count[i]
                            s = s0
                            while s < e:
                                m, s = _hits(bpos, s, e, xi, yi, zi, h2, found, found_r2)
                                for q in range(m):
                                    j = found[q]
                                    rho += bpsi[slot(j)] * kernel_w(math.sqrt(found_r2[q]), h, kind)
                                    if kw < wwidth:
                                        wnbr[i, kw] = j
                                    kw += 1
                            wnbr_count[i] = kw
                            out[i] += rho
        a = b

def run(sim, label):
    g = sim.grid; n = sim.pool.n; a = sim.pool.arrays; w = sim.walls; nl = sim.neighbours
    sim.update_neighbours()
    if g.reach != 1:
        print("reach", g.reach, "skip"); return
    if not hasattr(w, "grid"):
        sys.exit("the walls' cell table this script walks went with the half-cell tables (f2e86af, "
                 "docs/speed.md, Twenty-second session): run it on 6039eff")
    def engine():
        nl.density(a["position"], a["mass"], n, g, w, sim.support, sim.kernel, a["density"])
    nbr = nl.nbr.copy(); cnt = nl.count.copy(); wnbr = nl.wall_nbr.copy(); wcnt = nl.wall_count.copy(); out = np.zeros(n)
    def cm(xwin):
        def f():
            cell_major(a["position"], a["mass"], n, g.cell, g.span, g.dims, sim.support, sim.kernel, w.position, w.psi, w.grid.span,
                       nbr, cnt, wnbr, wcnt, out, xwin, g.lo, g.cell_size)
        return f
    engine(); cm(False)(); cm(True)()
    ref = a["density"][:n].copy()
    print(label, "n", n, "max |drho|/rho", np.abs(out - ref).max() / ref.max(), "counts equal", np.array_equal(cnt[:n], nl.count[:n]), np.array_equal(wcnt[:n], nl.wall_count[:n]))
    res = {"engine": [], "cell-major": [], "cell-major+gap cull": []}
    for rnd in range(5):
        for name, fn in (("engine", engine), ("cell-major", cm(False)), ("cell-major+gap cull", cm(True))):
            ts = []
            for _ in range(5):
                t = time.perf_counter(); fn(); ts.append(time.perf_counter() - t)
            res[name].append(min(ts))
    for k, v in res.items():
        print(f"  {k}: " + " ".join(f"{1e3*x:.2f}" for x in v) + f" ms (min {1e3*min(v):.2f})")

from states import peer_at, fountain
run(peer_at(0.3), "peer 0.3 s")
run(peer_at(0.8), "peer 0.8 s")
run(fountain(), "fountain")
