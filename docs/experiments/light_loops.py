"""The light loops' serial branch (``kernels.LIGHT_PARALLEL_MIN``) against every light loop parallel, in one
process on one fountain, alternating (docs/speed.md, *Twenty-third session*).

    python docs/experiments/light_loops.py --threads 2 --rounds 40

The "parallel" variant is each light kernel compiled again from its own source with its module's
``LIGHT_PARALLEL_MIN`` read as 0 while it compiles, so it always takes its ``prange`` branch (the engine
before the change). The script alternates the two sets of kernels every 100 steps of the DFSPH fountain
with closing speeds (``states.fountain``), in turn A-B and B-A, so both see the same state and the same
minutes of a machine whose speed drifts; it prints each variant's ms per step and the per-round difference.
Both give the same bits: each round's state is the other's.
"""
from __future__ import annotations

import argparse
import time

import numba
import numpy as np

import states

#: (module, kernel) of every light loop with a serial branch
LIGHT = (("fountain_sim.sph.simulation", ("_symplectic_euler", "_max_norms", "_fill3")),
         ("fountain_sim.sph.solvers.dfsph", ("dfsph_factors", "_predict", "_finish")),
         ("fountain_sim.sph.boundary", ("clamp_to_domain",)),
         ("fountain_sim.sph.effects", ("_floor",)),
         ("fountain_sim.sph.grid", ("_assign_cells", "_order_cells_by_x")),
         ("fountain_sim.sph.state", ("_gather_groups", "_gather_1d", "_gather_2d")))


def variants():
    """(as committed, always parallel): lists of (module, name, dispatcher) to set in turn. The loops that
    compiled code calls stay as committed in both: the density pass's reset (inside ``_density_and_lists``)
    and the warm starts (``dfsph._warm``, from ``_start_solve``)."""
    import importlib

    committed, parallel = [], []
    for module_name, names in LIGHT:
        module = importlib.import_module(module_name)
        for name in names:
            fn = getattr(module, name)
            options = {k: v for k, v in fn.targetoptions.items() if k not in ("cache", "nopython")}
            committed.append((module, name, fn))
            parallel.append((module, name, numba.njit(**options)(fn.py_func)))
    return committed, parallel


def use(kernels) -> None:
    for module, name, fn in kernels:
        setattr(module, name, fn)
        for other in ("fountain_sim.sph.simulation", "fountain_sim.sph.solvers.dfsph"):  # names imported there
            import importlib

            m = importlib.import_module(other)
            if getattr(m, name, None) is not None and m is not module:
                setattr(m, name, fn)


def compile_parallel(sim, parallel) -> None:
    """Steps the fountain with the parallel set while each module reads LIGHT_PARALLEL_MIN as 0, so those
    kernels compile with the serial branch cut off; then restores the threshold."""
    modules = {m for m, _, _ in parallel}
    saved = {m: m.LIGHT_PARALLEL_MIN for m in modules}
    try:
        for m in modules:
            m.LIGHT_PARALLEL_MIN = 0
        use(parallel)
        for _ in range(20):
            sim.step()
    finally:
        for m, v in saved.items():
            m.LIGHT_PARALLEL_MIN = v


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=40)
    ap.add_argument("--steps", type=int, default=100)
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    sim = states.fountain()
    committed, parallel = variants()
    compile_parallel(sim, parallel)
    times = {"as committed": [], "every light loop parallel": []}
    sets = {"as committed": committed, "every light loop parallel": parallel}
    names = list(times)
    for r in range(args.rounds):
        for name in (names if r % 2 == 0 else names[::-1]):
            use(sets[name])
            t0 = time.perf_counter()
            for _ in range(args.steps):
                sim.step()
            times[name].append(1e3 * (time.perf_counter() - t0) / args.steps)
    print(f"the fountain ({sim.pool.n} particles, {args.threads} threads), {args.rounds} rounds of {args.steps} "
          "steps each, ms a step:")
    for name, t in times.items():
        print(f"  {name:<26} median {np.median(t):.3f}, fastest {min(t):.3f}")
    d = 1e3 * (np.array(times["as committed"]) - np.array(times["every light loop parallel"]))
    print(f"  as committed - parallel per round: median {np.median(d):+.0f} us, committed faster in "
          f"{int((d < 0).sum())} of {d.size}")


if __name__ == "__main__":
    main()
