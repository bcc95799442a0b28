"""The density pass with the walls' half-cell tables against the pass before them, on one state
(docs/speed.md, *Twenty-second session*).

    python docs/experiments/half_cell_walls.py --case fountain --threads 1
    python docs/experiments/half_cell_walls.py --case peer --threads 2 [--at 0.3]

The pass before (``fountain_sim/sph/density.py`` at ``--before``, default 6039eff, whose wall
candidates were the walls in the grid's rows of cells around the particle, each row cut at the reach
left in x) is taken from git, imported beside the real module, and called with the walls' own cell
table (``boundary.wall_grid``, which the engine keeps only while it builds the tables). The pass as
it is now tests the walls of the particle's half cell (``boundary.half_cell_tables``). Both run in
turn on the same state, six rounds of each; the script prints every round's ms per pass and the
fastest, whether the fluid and wall lists are the same (they come in the same order), the largest
relative difference of the densities (the wall terms are now summed after the fluid ones instead of
row by row, so the last bits may differ), and how many wall candidates a particle with walls tested
in each (counted in Python on a sample of the particles).
"""
from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

import fountain_sim.sph.density as real
from fountain_sim.sph.boundary import wall_grid
from fountain_sim.sph.grid import row_span
from states import fountain, peer_at, slab_layout, slab_table

ROOT = Path(__file__).resolve().parents[2]


def before(rev: str, where: Path):
    """density.py as of ``rev``, importing the real grid and kernels modules."""
    text = subprocess.run(["git", "show", f"{rev}:fountain_sim/sph/density.py"], cwd=ROOT, check=True,
                          capture_output=True, text=True).stdout
    text = text.replace("from .grid import", "from fountain_sim.sph.grid import").replace(
        "from .kernels import", "from fountain_sim.sph.kernels import").replace("cache=True", "cache=False")
    path = where / "density_before.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def wall_span(sim):
    """The walls' cell table (the walls are sorted already: the sort keeps their order)."""
    w = sim.walls
    g = wall_grid(sim.lo, sim.hi, sim.support, w.n, sim.grid.reach)
    g.sort(w.position, w.n)
    return g.span


def candidates(sim, span, sample: int = 400) -> tuple[float, float]:
    """Mean wall candidates tested per particle with any, before (the rows of cells, each cut at the
    reach left in x) and now (its half cell's table), over up to ``sample`` such particles."""
    g, w, n = sim.grid, sim.walls, sim.pool.n
    pos, h = sim.pool.arrays["position"], sim.support
    d = g.dims
    old, new, seen = 0, 0, 0
    for i in range(n):
        c = int(g.cell[i])
        if w.first[c] < 0:
            continue
        cx, cy, cz = c % d[0], (c // d[0]) % d[1], c // (d[0] * d[1])
        x, y, z = pos[i]
        half = w.first[c] + (x >= g.lo[0] + (cx + 0.5) * g.cell_size) + 2 * (y >= g.lo[1] + (cy + 0.5) * g.cell_size) \
            + 4 * (z >= g.lo[2] + (cz + 0.5) * g.cell_size)
        new += int(w.spans[half, 1] - w.spans[half, 0])
        for dz in range(-g.reach, g.reach + 1):
            for dy in range(-g.reach, g.reach + 1):
                zz, yy = cz + dz, cy + dy
                if not (0 <= zz < d[2] and 0 <= yy < d[1]):
                    continue
                gz = real.slab_gap(z, zz, g.lo[2], g.cell_size, d[2])
                gy = real.slab_gap(y, yy, g.lo[1], g.cell_size, d[1])
                if gy * gy + gz * gz >= h * h:
                    continue
                x_end = x + np.sqrt(h * h - gy * gy - gz * gz)
                s, e = row_span(span, d, cx, yy, zz, g.reach)
                old += int(np.count_nonzero(w.position[s:e, 0] < x_end)) if s < e else 0
        seen += 1
        if seen == sample:
            break
    return old / max(seen, 1), new / max(seen, 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=("peer", "fountain"), default="fountain")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--at", type=float, default=0.3, help="simulated seconds of the peer case first")
    ap.add_argument("--before", default="6039eff", help="the revision whose density pass is the 'before'")
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    sim = peer_at(args.at) if args.case == "peer" else fountain()
    sim.update_neighbours()
    nl, a, n, g, w = sim.neighbours, sim.pool.arrays, sim.pool.n, sim.grid, sim.walls
    thick, workers, axis = slab_layout(sim)
    out = np.zeros(a["density"].shape[0])
    repeat = 30 if args.case == "peer" else 2000
    common = (a["position"], a["mass"], n, g.cell, g.span, g.dims, g.lo, g.cell_size, g.reach, sim.support, sim.kernel,
              w.position, w.psi)
    lists = (thick, workers, axis, slab_table(sim, axis), nl.nbr, nl.count, nl.wall_nbr, nl.wall_count, out)
    with tempfile.TemporaryDirectory() as tmp:
        old = before(args.before, Path(tmp))
        span = wall_span(sim)
        runs = {"before": lambda: old._density_and_lists(*common, span, *lists),
                "half cells": lambda: real._density_and_lists(*common, w.first, w.spans, w.rows, *lists)}
        results = {}
        for label, run in runs.items():
            run()
            results[label] = (out[:n].copy(), nl.count[:n].copy(), nl.nbr[:n].copy(), nl.wall_count[:n].copy(),
                              nl.wall_nbr[:n].copy())
        (r0, c0, l0, wc0, wl0), (r1, c1, l1, wc1, wl1) = results.values()
        fluid_same = np.array_equal(c0, c1) and all(np.array_equal(l0[i, :c0[i]], l1[i, :c1[i]]) for i in range(n))
        wall_same = np.array_equal(wc0, wc1) and all(np.array_equal(wl0[i, :wc0[i]], wl1[i, :wc1[i]]) for i in range(n))
        old_c, new_c = candidates(sim, span)
        print(f"{args.case}: {n} particles, {w.n} wall particles, reach {g.reach}, {args.threads} thread(s); "
              f"{int((w.first[g.cell[:n]] >= 0).sum())} particles with walls in reach of their cell, "
              f"{w.rows.size:,} half-cell rows ({(w.first.nbytes + w.spans.nbytes + w.rows.nbytes) / 2**20:.1f} MiB)")
        print(f"  fluid lists the same: {fluid_same}; wall lists the same: {wall_same}; densities differ by at most "
              f"{float(np.max(np.abs(r1 - r0) / r0)):.1e} (relative); wall candidates a particle with walls: "
              f"{old_c:.1f} before, {new_c:.1f} now, for {float(wc1[w.first[g.cell[:n]] >= 0].mean()):.1f} neighbours")
        times = {label: [] for label in runs}
        for _ in range(6):
            for label, run in runs.items():
                t0 = time.perf_counter()
                for _ in range(repeat):
                    run()
                times[label].append(1e3 * (time.perf_counter() - t0) / repeat)
        print(f"  ms per density pass, {repeat} passes a round, alternating:")
        for label, ts in times.items():
            print(f"  {label:<11} " + " ".join(f"{t:.3f}" for t in ts) + f"  fastest {min(ts):.3f}")


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    main()
