"""The density pass against variants of itself, on one state (docs/speed.md, *Sixteenth session*).

    python docs/experiments/density_variants.py --case peer --threads 1 [--at 0.3]
    python docs/experiments/density_variants.py --case fountain --threads 2

Each variant is ``fountain_sim/sph/density.py`` with one textual patch, written to a temporary
directory and imported beside the real module; a patch that no longer applies stops the script (the
source moved on since the measurement). The real pass and each variant run in turn on the same
state, six rounds of each, and the script prints every round's ms per pass and the fastest.

- ``no_lists``, ``no_kernel``, ``no_walls``, ``no_fluid_hits``: knock-outs (wrong results, timing
  only): what the list writes, the kernel evaluations, the wall rows and all work on fluid neighbours
  cost, so what is left is walking the rows and testing candidates.
- ``skip_left_sqrt``, ``skip_left``: a row's walk starts at the first cell that can hold a neighbour
  (cells right of x_i - sqrt(h^2 - gy^2 - gz^2) only), found from the square root or, in the second,
  by comparing squares; the same densities and lists to the bit.
- ``walls_near``: a per-cell flag, built once from the static walls, says whether any wall particle
  lies in the cell's reach; particles in cells without one skip their wall rows (the same results).
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import tempfile
import time
from pathlib import Path

import numba
import numpy as np

import fountain_sim.sph.density as real
from states import fountain, peer_at, slab_layout, slab_table

SOURCE = Path(real.__file__).read_text()

PATCHES = {
    "no_lists": [("""                            if k < width:
                                nbr[i, k] = j
                            k += 1
                            kj = nbr_count[j]
                            if kj < width:
                                nbr[j, kj] = i
                            nbr_count[j] = kj + 1""", """                            k += 1""")],
    "no_kernel": [("""                            w = kernel_w(math.sqrt(found_r2[q]), h, kind)
                            rho += mass[j] * w""", """                            w = found_r2[q]
                            rho += mass[j] * w""")],
    "no_walls": [("has_walls = bpos.shape[0] > 0", "has_walls = False")],
    "no_fluid_hits": [("""                        for q in range(m):
                            j = found[q]
                            w = kernel_w""", """                        for q in range(0):
                            j = found[q]
                            w = kernel_w""")],
}
_ROW = """                x_end = xi + math.sqrt(h2 - gy * gy - gz * gz) + margin
                if dz > 0 or (dz == 0 and dy >= 0):  # a forward row: fluid pairs (i, j > i)
                    s, e = row_span(span, dims, cx, y, z, reach)
"""
_ROW_FROM_C0 = """                if dz > 0 or (dz == 0 and dy >= 0):  # a forward row: fluid pairs (i, j > i)
                    s, e = span[base + c0, 0], span[base + cx + reach, 1]
"""
_WALL_ROW = ("""                    s, e = row_span(bspan, dims, cx, y, z, reach)""",
             """                    s, e = bspan[base + c0, 0], bspan[base + cx + reach, 1]""")
PATCHES["skip_left_sqrt"] = [
    (_ROW, """                rx = math.sqrt(h2 - gy * gy - gz * gz) + margin
                x_end = xi + rx
                c0 = min(max(int(math.floor((xi - rx - lo[0]) / cell_size)), cx - reach), cx)
                base = dims[0] * (y + dims[1] * z)
""" + _ROW_FROM_C0), _WALL_ROW]
PATCHES["skip_left"] = [
    (_ROW, """                rem = h2 - gy * gy - gz * gz
                x_end = xi + math.sqrt(rem) + margin
                c0 = cx - reach
                for q in range(reach, 0, -1):
                    d = xi - (lo[0] + (cx - q + 1) * cell_size)
                    if d * d >= rem + 1e-8 * h2:
                        c0 = cx - q + 1
                base = dims[0] * (y + dims[1] * z)
""" + _ROW_FROM_C0), _WALL_ROW]
PATCHES["walls_near"] = [
    ("layers, workers, axis, starts, nbr, nbr_count, wnbr, wnbr_count, out):",
     "layers, workers, axis, starts, nbr, nbr_count, wnbr, wnbr_count, out, near):"),
    ("bspan, nbr, nbr_count, wnbr, wnbr_count, out, first, last)",
     "bspan, nbr, nbr_count, wnbr, wnbr_count, out, first, last, near)"),
    ("first_at_or_after(cell, n, z1 * plane))", "first_at_or_after(cell, n, z1 * plane), near)"),
    ("nbr, nbr_count, wnbr, wnbr_count, out, first, last):", "nbr, nbr_count, wnbr, wnbr_count, out, first, last, near):"),
    ("""        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        mi = mass[i]""", """        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        walls_here = has_walls and near[c] != 0
        mi = mass[i]"""),
    ("""                if has_walls:
                    s, e = row_span(bspan""", """                if walls_here:
                    s, e = row_span(bspan"""),
]
NEAR_TABLE = '''

@njit(cache=False)
def walls_near(bspan, dims, reach):
    """1 for each cell whose reach holds a wall particle (the walls are static: built once)."""
    out = np.zeros(dims[0] * dims[1] * dims[2], dtype=np.uint8)
    for z in range(dims[2]):
        for y in range(dims[1]):
            for x in range(reach, dims[0] - reach):
                for dz in range(-reach, reach + 1):
                    for dy in range(-reach, reach + 1):
                        if 0 <= z + dz < dims[2] and 0 <= y + dy < dims[1]:
                            s, e = row_span(bspan, dims, x, y + dy, z + dz, reach)
                            if s < e:
                                out[x + dims[0] * (y + dims[1] * z)] = 1
    return out
'''


def variant(name: str, where: Path):
    """The density module with ``name``'s patches applied, imported from ``where``."""
    text = SOURCE.replace("from .grid import", "from fountain_sim.sph.grid import").replace(
        "from .kernels import", "from fountain_sim.sph.kernels import").replace("cache=True", "cache=False")
    for old, new in PATCHES[name]:
        if old not in text:
            sys.exit(f"{name}: the patch no longer applies to {real.__file__}")
        text = text.replace(old, new)
    if name == "walls_near":
        text += NEAR_TABLE
    path = where / f"density_{name}.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=("peer", "fountain"), default="peer")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--at", type=float, default=0.3, help="simulated seconds of the peer case first")
    ap.add_argument("--variants", nargs="*", default=list(PATCHES))
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    sim = peer_at(args.at) if args.case == "peer" else fountain()
    sim.update_neighbours()
    nl, a, n, g, w = sim.neighbours, sim.pool.arrays, sim.pool.n, sim.grid, sim.walls
    thick, workers, axis = slab_layout(sim)
    out = np.zeros(a["density"].shape[0])
    repeat = 30 if args.case == "peer" else 2000
    print(f"{args.case}: {n} particles, reach {g.reach}, {args.threads} thread(s); ms per density pass, "
          f"{repeat} passes a round")

    def run(module, *extra):
        module._density_and_lists(a["position"], a["mass"], n, g.cell, g.span, g.dims, g.lo, g.cell_size, g.reach,
                                  sim.support, sim.kernel, w.position, w.psi, w.grid.span, thick, workers, axis,
                                  slab_table(sim, axis), nl.nbr, nl.count, nl.wall_nbr, nl.wall_count, out, *extra)

    with tempfile.TemporaryDirectory() as tmp:
        for name in args.variants:
            module = variant(name, Path(tmp))
            extra = (module.walls_near(w.grid.span, g.dims, g.reach),) if name == "walls_near" else ()
            if extra:
                print(f"  {extra[0][g.cell[:n]].mean():.1%} of the particles have a wall within reach of their cell")
            run(real)
            reference = (out.copy(), nl.nbr.copy(), nl.wall_nbr.copy())
            run(module, *extra)
            same = all(np.array_equal(x, y) for x, y in zip(reference, (out, nl.nbr, nl.wall_nbr)))
            times = {"current": [], name: []}
            for _ in range(6):
                for label, mod, more in (("current", real, ()), (name, module, extra)):
                    t0 = time.perf_counter()
                    for _ in range(repeat):
                        run(mod, *more)
                    times[label].append(1e3 * (time.perf_counter() - t0) / repeat)
            run(real)  # leave the real lists
            verdict = "knock-out: results not compared" if name.startswith("no_") else \
                f"results {'identical' if same else 'differ'}"
            for label, values in times.items():
                print(f"  {label:15s} " + " ".join(f"{v:.3f}" for v in values) + f"  fastest {min(values):.3f}"
                      + (f"  ({verdict})" if label == name else ""))


if __name__ == "__main__":
    main()
