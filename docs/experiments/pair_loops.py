"""DFSPH's pair loops on the peer dam break, in other layouts and forms (docs/speed.md, *Nineteenth session*).

    python docs/experiments/pair_loops.py errors [--threads 1] [--rounds 5] [--at 0.3]
    python docs/experiments/pair_loops.py fill   [--threads 1] [--rounds 5] [--at 0.3]

After ``--at`` simulated seconds the step's lists and pair rows are built as usual; then each variant
is timed on copies of them, all variants in turn in each round (this machine's speed drifts within
minutes), and each variant's fastest round printed (a round: ten calls), with its cost per entry.

``errors``: the sum sum_k V_j grad W_ij . (v_i - v_j) of ``dfsph_errors`` over every row, serial
(``--threads`` sets only the read's threads), with the rows as committed (``[i, c, k]``: each
component a run of the row, int16 offsets and entries), as ``[i, k, 4]`` (an entry's three
components and its offset side by side; the velocities padded to four), the same with the fourth
lane summed too (so all four may pair up in one vector), and as CSR (rows without padding,
``[q, 3]``). Also a 64 MB read, for the memory's speed.

``fill``: the fluid half of ``pairs._fill`` (offset, V_j grad W_ij in 16-bit fixed point, the sums),
by the engine itself (``pairs._fill``, no wall rows), as a ``prange`` over blocks as the engine has it
(numba marks a parfor's arrays noalias when it finds no alias), the same compiled serially (no
noalias), without the row stores (offsets and entries: only the sums), with the largest |j - i|
tracked as the engine does, with float32 entries, and with the int16 entries converted through int32.
"""
from __future__ import annotations

import argparse
import math
import time

import numba
import numpy as np
from numba import njit, prange

from fountain_sim.sph.kernels import FASTMATH, kernel_grad_factor
from fountain_sim.sph.pairs import _entry, _fill

BLOCKS = 256


# ------------------------------------------------------------------------------------------- errors
@njit(fastmath=FASTMATH)
def rows_ick(vel, n, offset, count, fluid, out):
    for i in range(n):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        s = 0.0
        for k in range(count[i]):
            j = i + offset[i, k]
            s += fluid[i, 0, k] * (vx - vel[j, 0]) + fluid[i, 1, k] * (vy - vel[j, 1]) + \
                fluid[i, 2, k] * (vz - vel[j, 2])
        out[i] = s


def _rows_ik4(four_lanes: bool):
    """The sum over ``[i, k, 4]`` rows (gx, gy, gz, offset) with velocities padded to four (0 in the fourth):
    three lanes, or all four (the fourth adds offset * 0), so that they may pair up in one vector."""
    @njit(fastmath=FASTMATH)
    def rows_ik4(vel4, n, count, rows4, out):
        for i in range(n):
            a0 = 0.0
            a1 = 0.0
            a2 = 0.0
            a3 = 0.0
            for k in range(count[i]):
                j = i + rows4[i, k, 3]
                a0 += rows4[i, k, 0] * (vel4[i, 0] - vel4[j, 0])
                a1 += rows4[i, k, 1] * (vel4[i, 1] - vel4[j, 1])
                a2 += rows4[i, k, 2] * (vel4[i, 2] - vel4[j, 2])
                if four_lanes:
                    a3 += rows4[i, k, 3] * (vel4[i, 3] - vel4[j, 3])
            out[i] = a0 + a1 + a2 + a3
    return rows_ik4


@njit(fastmath=FASTMATH)
def rows_csr(vel, n, ptr, offs, g, out):
    for i in range(n):
        vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
        s = 0.0
        for q in range(ptr[i], ptr[i + 1]):
            j = i + offs[q]
            s += g[q, 0] * (vx - vel[j, 0]) + g[q, 1] * (vy - vel[j, 1]) + g[q, 2] * (vz - vel[j, 2])
        out[i] = s


@njit(parallel=True)
def read_all(a):
    s = 0
    for i in prange(a.size):
        s += a[i]
    return s


def error_variants(sim):
    c, nl, n, a = sim.solver.pairs, sim.neighbours, sim.pool.n, sim.pool.arrays
    vel = np.ascontiguousarray(a["velocity"][:n])
    count = np.ascontiguousarray(nl.count[:n])
    offset, fluid = np.ascontiguousarray(c.index[:n]), np.ascontiguousarray(c.fluid[:n])
    width = offset.shape[1]
    rows4 = np.zeros((n, width, 4), np.int16)
    rows4[:, :, :3] = fluid.transpose(0, 2, 1)
    rows4[:, :, 3] = offset
    vel4 = np.zeros((n, 4))
    vel4[:, :3] = vel
    filled = np.arange(width)[None, :] < count[:, None]
    ptr = np.zeros(n + 1, np.int64)
    ptr[1:] = np.cumsum(count)
    offs, g = offset[filled], np.ascontiguousarray(fluid.transpose(0, 2, 1)[filled])
    out = np.zeros(n)
    print(f"rows [i, c, k]: width {width}, {count.mean():.1f} entries a row, "
          f"{(offset.nbytes + fluid.nbytes) / 1e6:.1f} MB (CSR {(offs.nbytes + g.nbytes + ptr.nbytes) / 1e6:.1f} MB)")
    return int(count.sum()), {
        "[i, c, k] as committed": (rows_ick, (vel, n, offset, count, fluid, out)),
        "[i, k, 4]": (_rows_ik4(False), (vel4, n, count, rows4, out)),
        "[i, k, 4], four lanes": (_rows_ik4(True), (vel4, n, count, rows4, out)),
        "CSR [q, 3]": (rows_csr, (vel, n, ptr, offs, g, out)),
    }


# --------------------------------------------------------------------------------------------- fill
@njit(fastmath=FASTMATH, inline="always")
def _via_int32(x):
    """_entry for int16 rows, the rounded value converted to int32 first (its vector form is one instruction)."""
    return np.int32(min(max(np.rint(x), -32767.0), 32767.0))


def _fill_body(stores: bool, far_tracked: bool, int32_first: bool = False):
    """The fluid half of pairs._fill_row over particles lo..hi-1; returns the largest |j - i| (if tracked)."""
    @njit(fastmath=FASTMATH, inline="always")
    def body(lo, hi, pos, mass, nbr, count, h, kind, inv_rho0, inv_unit, index, fluid, fsum, fsq):
        far = 0
        for i in range(lo, hi):
            xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
            sx = 0.0
            sy = 0.0
            sz = 0.0
            sq = 0.0
            for k in range(count[i]):
                j = nbr[i, k]
                if stores:
                    index[i, k] = j - i
                if far_tracked:
                    far = max(far, abs(j - i))
                d0 = xi - pos[j, 0]
                d1 = yi - pos[j, 1]
                d2 = zi - pos[j, 2]
                f = mass[j] * inv_rho0 * kernel_grad_factor(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h, kind)
                a0, a1, a2 = f * d0, f * d1, f * d2
                if stores and int32_first:
                    fluid[i, 0, k] = _via_int32(a0 * inv_unit)
                    fluid[i, 1, k] = _via_int32(a1 * inv_unit)
                    fluid[i, 2, k] = _via_int32(a2 * inv_unit)
                elif stores:
                    fluid[i, 0, k] = _entry(a0 * inv_unit, fluid)
                    fluid[i, 1, k] = _entry(a1 * inv_unit, fluid)
                    fluid[i, 2, k] = _entry(a2 * inv_unit, fluid)
                sx += a0
                sy += a1
                sz += a2
                sq += a0 * a0 + a1 * a1 + a2 * a2
            fsum[i, 0] = sx
            fsum[i, 1] = sy
            fsum[i, 2] = sz
            fsq[i] = sq
        return far
    return body


def _in_blocks(body):
    @njit(fastmath=FASTMATH, parallel=True)
    def fill(pos, mass, n, nbr, count, h, kind, inv_rho0, inv_unit, index, fluid, fsum, fsq):
        size = (n + BLOCKS - 1) // BLOCKS
        farthest = np.zeros(BLOCKS, dtype=np.int64)
        for b in prange(BLOCKS):
            farthest[b] = body(b * size, min(n, (b + 1) * size), pos, mass, nbr, count, h, kind, inv_rho0,
                               inv_unit, index, fluid, fsum, fsq)
        return farthest.max()
    return fill


def _serial(body):
    @njit(fastmath=FASTMATH)
    def fill(pos, mass, n, nbr, count, h, kind, inv_rho0, inv_unit, index, fluid, fsum, fsq):
        return body(0, n, pos, mass, nbr, count, h, kind, inv_rho0, inv_unit, index, fluid, fsum, fsq)
    return fill


def fill_variants(sim):
    c, nl, n, a = sim.solver.pairs, sim.neighbours, sim.pool.n, sim.pool.arrays
    rho0 = sim.values["fluid.rest_density"]

    def args(entries=None, unit=c.unit):
        fluid = c.fluid.copy() if entries is None else c.fluid.astype(entries)
        return (a["position"], a["mass"], n, nl.nbr, nl.count, sim.support, sim.kernel, 1.0 / rho0, 1.0 / unit,
                c.index.copy(), fluid, np.zeros((n, 3)), np.zeros(n))

    b, g = sim.walls, sim.values["gravity"]
    no_walls = np.zeros_like(nl.wall_count)

    def engine(pos, mass, n, nbr, count, h, kind, inv_rho0, inv_unit, index, fluid, fsum, fsq):
        return _fill(pos, mass, a["density"], n, nbr, count, h, kind, b.position, b.psi, nl.wall_nbr, no_walls, rho0,
                     g[0], g[1], g[2], c.unit, index, fluid, fsum, fsq, c.wall, c.wall_up, c.wall_sum, c.wall_up_sum,
                     c.wall_up_min, None)

    return int(nl.count[:n].sum()), {
        "pairs._fill, no wall rows": (engine, args()),
        "prange, as committed": (_in_blocks(_fill_body(True, False)), args()),
        "serial (no noalias)": (_serial(_fill_body(True, False)), args()),
        "prange, no row stores": (_in_blocks(_fill_body(False, False)), args()),
        "prange, |j - i| tracked": (_in_blocks(_fill_body(True, True)), args()),
        "prange, float32 entries": (_in_blocks(_fill_body(True, False)), args(np.float32, 1.0)),
        "prange, int16 via int32": (_in_blocks(_fill_body(True, False, True)), args()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("errors", "fill"))
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--at", type=float, default=0.3)
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    from fountain_sim.bench.peers import cpu_text
    from states import peer_rows_at

    sim = peer_rows_at(args.at)
    print(f"peer dam break at {sim.time:.3f} s: {sim.pool.n} particles, {args.threads} thread(s) on {cpu_text()}")
    entries, variants = (error_variants if args.what == "errors" else fill_variants)(sim)
    if args.what == "errors":
        big = np.ones(64 * 2 ** 20 // 8, np.int64)
        variants["(a 64 MB read)"] = (read_all, (big,))
    best = {name: math.inf for name in variants}
    for fn, fargs in variants.values():
        fn(*fargs)  # compile
    for _ in range(args.rounds):
        for name, (fn, fargs) in variants.items():
            t0 = time.perf_counter()
            for _ in range(10):
                fn(*fargs)
            best[name] = min(best[name], (time.perf_counter() - t0) / 10)
    for name, t in best.items():
        per = (f"{64 * 2 ** 20 / t / 1e9:.1f} GB/s" if name.startswith("(") else f"{1e9 * t / entries:.1f} ns an entry")
        print(f"  {name:26s} {1e3 * t:7.2f} ms  {per}")


if __name__ == "__main__":
    main()
