"""How the threads share the density pass and the Gauss-Seidel sweep: the slab layouts, timed alone on
one state, the passes' calls interleaved in this process (docs/speed.md, *Twenty-eighth session*).

    python docs/experiments/slab_layouts.py density [--at 0.1 0.5 0.95] [--fountain 5000 9000] [--rounds 3]
    python docs/experiments/slab_layouts.py steps [--start 0.2] [--end 0.85]
    python docs/experiments/slab_layouts.py sweeps [--at 0.1 0.3 0.5] [--fountain 5000] [--rounds 3]

``density``: the density pass (``density._density_and_lists``) on the peer dam break at each ``--at``
second and on the DFSPH fountain of each ``--fountain`` count (``fountain_bench realtime``'s, after one
emitter lifetime), at 2 threads with each layout, z slabs, y slabs and the runs (``SLABS_RUNS``; the runs
are one, all of it, where the water is too shallow for them), z slabs by a prange over each phase's
slabs (a kernel compiled here), and at 1 thread (one slab): the minimum
and median ms of ``--rounds`` x 10 calls (200 on the fountain), and which layout ``_slab_plan`` picks.

``steps``: the peer dam break from its start, every other step's density pass on the layout the plan
had before the runs (z slabs where it now picks the runs), the stage's mean and median over the steps
from ``--start`` to ``--end`` seconds, where the plan picks the runs.

``sweeps``: one Gauss-Seidel sweep (``dfsph.dfsph_sweep``) at 2 threads on ``sweep_plan``'s plan and on
z and y slabs built here, each slab to the thread of its band (``sweep_bands``, the engine's), and the
chosen plan with the slabs dealt round the threads as before (every workers-th slab of a phase) and
by a prange over each phase's slabs (kernels compiled here, not cached), and at 1 thread.
"""
from __future__ import annotations

import argparse
import sys
import time

import numba
import numpy as np
from numba import njit, prange

from fountain_sim.sph import density as D
from fountain_sim.sph.kernels import FASTMATH
from fountain_sim.sph.solvers import dfsph as S


def fountain_at(count: int):
    """The DFSPH fountain of ``fountain_bench realtime`` at ``count`` (closing speeds) after one lifetime."""
    from fountain_sim.bench.realtime import EMITTER_LIFETIME_S, fountain_with
    from fountain_sim.sph import Scene, Simulation

    sim = Simulation(Scene.load(str(fountain_with(count, "dfsph", None, "closing")[0])))
    sim.advance(EMITTER_LIFETIME_S)
    return sim


def states(at: list[float], counts: list[int]):
    from states import peer_at

    for t in at:
        yield f"peer dam break at {t} s", peer_at(t)
    for count in counts:
        yield f"fountain at count {count}", fountain_at(count)


def timed(fn, rounds: int, calls: int) -> list[float]:
    out = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        out.append(1e3 * (time.perf_counter() - t0) / calls)
    return out


def interleaved(variants: dict, rounds: int, calls: int) -> dict[str, list[float]]:
    for fn in variants.values():
        fn()
    times = {name: [] for name in variants}
    for _ in range(rounds):
        for name, fn in variants.items():
            times[name] += timed(fn, 1, calls)
    return times


def report(times: dict[str, list[float]]) -> None:
    for name, t in times.items():
        print(f"  {name:28s} min {min(t):.3f}  median {float(np.median(t)):.3f} ms")


@njit(parallel=True, fastmath=FASTMATH)
def dynamic_z_slabs(pos, mass, n, cell, span, dims, lo, cell_size, reach, h, kind, bpos, bpsi, bfirst, bspans, brows,
                    layers, nbr, nbr_count, wnbr, wnbr_count, out):
    """``_density_and_lists``' z slabs with a prange over each phase's slabs (numba's TBB layer hands the
    threads contiguous blocks of it) instead of every workers-th slab pair to each thread."""
    self_w = D.kernel_w(0.0, h, kind)
    for i in prange(n):
        nbr_count[i] = 0
        out[i] = mass[i] * self_w
    plane = dims[0] * dims[1]
    pair_first = cell[0] // plane // (2 * layers)
    pairs = cell[n - 1] // plane // (2 * layers) - pair_first + 1
    for phase in range(2):
        for pair in prange(pairs):
            z0 = (2 * (pair_first + pair) + phase) * layers
            z1 = min(z0 + layers, dims[2])
            D._slab_pairs(pos, mass, n, cell, span, dims, lo, cell_size, reach, h, kind, bpos, bpsi, bfirst, bspans,
                          brows, nbr, nbr_count, wnbr, wnbr_count, out, D.first_at_or_after(cell, n, z0 * plane),
                          D.first_at_or_after(cell, n, z1 * plane))


def density(args) -> None:
    for label, sim in states(args.at, args.fountain):
        sim.update_neighbours()
        nl, g, n, a, w = sim.neighbours, sim.grid, sim.pool.n, sim.pool.arrays, sim.walls
        out = np.zeros(n)
        numba.set_num_threads(2)
        thick, workers, axis = nl.slab_layout(g, n)
        print(f"{label}: {n} particles; the plan picks {('z slabs', 'y slabs', 'runs')[axis]}, runs {list(nl._runs)}")

        def call(axis, thick, table, workers):
            return lambda: D._density_and_lists(a["position"], a["mass"], n, g.cell, g.span, g.dims, g.lo, g.cell_size,
                                                g.reach, sim.support, sim.kernel, w.position, w.psi, w.first, w.spans,
                                                w.rows, thick, workers, axis, table, nl.nbr, nl.count, nl.wall_nbr,
                                                nl.wall_count, out)
        calls = 10 if n > 20000 else 200
        variants = {"2 threads, z slabs": call(D.SLABS_Z, g.reach, nl._starts, 2),
                    "2 threads, y slabs": call(D.SLABS_Y, 2 * g.reach, nl._starts, 2),
                    "2 threads, runs": call(D.SLABS_RUNS, g.reach, nl._runs, 2),
                    "2 threads, z slabs, dynamic": lambda: dynamic_z_slabs(
                        a["position"], a["mass"], n, g.cell, g.span, g.dims, g.lo, g.cell_size, g.reach, sim.support,
                        sim.kernel, w.position, w.psi, w.first, w.spans, w.rows, g.reach, nl.nbr, nl.count, nl.wall_nbr,
                        nl.wall_count, out)}
        times = interleaved(variants, args.rounds, calls)
        numba.set_num_threads(1)
        times["1 thread, one slab"] = interleaved({"": call(D.SLABS_Z, int(g.dims[2]), nl._starts, 1)}, args.rounds,
                                                   calls)[""]
        numba.set_num_threads(2)
        report(times)


def steps(args) -> None:
    from states import peer

    numba.set_num_threads(2)
    plan = D.NeighbourLists.slab_layout
    before = [False]

    def layout(self, grid, n, layers=None, axis=None):
        chosen = plan(self, grid, n, layers, axis)
        if before[0] and chosen[2] == D.SLABS_RUNS:
            return plan(self, grid, n, layers, D.SLABS_Z)
        return chosen
    D.NeighbourLists.slab_layout = layout
    sim = peer()
    sim.step()
    spent = {True: [], False: []}
    k = 0
    while sim.time < args.end:
        before[0] = k % 2 == 1
        sim.step()
        if sim.time > args.start:
            spent[before[0]].append(1e3 * sim.stage_s["density"])
        k += 1
    for key, name in ((False, "runs (the plan as it is)"), (True, "z slabs (the plan before)")):
        print(f"  {name:28s} density stage mean {np.mean(spent[key]):.3f}  median {np.median(spent[key]):.3f} ms "
              f"over {len(spent[key])} steps")


@njit(fastmath=FASTMATH, inline="always")
def sweep_slab(s, starts, ends, first, offset, nbr_count, wnbr_count, fluid, unit, wall, wall_up, wall_sum,
               wall_up_sum, wall_up_min, density, rho0, dt, divergence, factor, weight, mass, inv_mass, scale, lift, vel,
               ksum, partial):
    """Slab s of a sweep, as ``dfsph_sweep`` sweeps it."""
    part = 0.0
    for r in range(first[s], first[s + 1]):
        for i in range(starts[r], ends[r]):
            part += S._gs_update(i, offset, nbr_count, wnbr_count, fluid, unit, wall, wall_up, wall_sum, wall_up_sum,
                                 wall_up_min, density, rho0, dt, divergence, factor, weight, mass, inv_mass, scale, lift,
                                 vel, ksum)
    partial[s] = part


@njit(parallel=True, fastmath=FASTMATH)
def round_robin_sweep(starts, ends, first, slabs, workers, offset, nbr_count, wnbr_count, fluid, unit, wall, wall_up,
                      wall_sum, wall_up_sum, wall_up_min, density, rho0, dt, divergence, factor, weight, mass, inv_mass,
                      scale, lift, vel, ksum, partial):
    """``dfsph_sweep`` before its bands: each phase's slabs dealt round the threads, every workers-th one."""
    for phase in range(3):
        for w in prange(workers):
            for s in range(phase + 3 * w, slabs, 3 * workers):
                sweep_slab(s, starts, ends, first, offset, nbr_count, wnbr_count, fluid, unit, wall, wall_up, wall_sum,
                           wall_up_sum, wall_up_min, density, rho0, dt, divergence, factor, weight, mass, inv_mass,
                           scale, lift, vel, ksum, partial)
    return partial[:slabs].sum()


@njit(parallel=True, fastmath=FASTMATH)
def dynamic_sweep(starts, ends, first, slabs, workers, offset, nbr_count, wnbr_count, fluid, unit, wall, wall_up,
                  wall_sum, wall_up_sum, wall_up_min, density, rho0, dt, divergence, factor, weight, mass, inv_mass,
                  scale, lift, vel, ksum, partial):
    """``dfsph_sweep`` with a prange over each phase's slabs (contiguous blocks of them to each thread)."""
    for phase in range(3):
        for q in prange((slabs - phase + 2) // 3):
            sweep_slab(phase + 3 * q, starts, ends, first, offset, nbr_count, wnbr_count, fluid, unit, wall, wall_up,
                       wall_sum, wall_up_sum, wall_up_min, density, rho0, dt, divergence, factor, weight, mass,
                       inv_mass, scale, lift, vel, ksum, partial)
    return partial[:slabs].sum()


def slab_plan(sim, slab_of: np.ndarray, slabs: int):
    """A sweep plan (``sweep_plan``'s form) of the slabs ``slab_of`` gives each sorted particle."""
    n = sim.pool.n
    change = np.flatnonzero(np.diff(slab_of)) + 1
    starts = np.concatenate([[0], change]).astype(np.int64)
    ends = np.concatenate([change, [n]]).astype(np.int64)
    runs_slab = slab_of[starts]
    order = np.argsort(runs_slab, kind="stable")
    first = np.searchsorted(runs_slab[order], np.arange(slabs + 1)).astype(np.int64)
    return starts[order], ends[order], first, slabs


def sweeps(args) -> None:
    for label, sim in states(args.at, args.fountain):
        sim.update_neighbours()
        sim.compute_density()
        solver = sim.solver
        solver._buffers()
        solver.pairs.update(sim)
        c, nl, n, a, g = solver.pairs, sim.neighbours, sim.pool.n, sim.pool.arrays, sim.grid
        S.dfsph_factors(n, c.fluid_sum, c.fluid_sq, c.wall_sum, solver.factor)
        chosen = S.sweep_plan(g.cell, n, g.dims, g.reach, *g.occupied_cells())
        cell = g.cell[:n]
        z_plan = slab_plan(sim, cell // (g.dims[0] * g.dims[1]) // g.reach, int(-(-g.dims[2] // g.reach)))
        y_plan = slab_plan(sim, (cell // g.dims[0]) % g.dims[1] // g.reach, int(-(-g.dims[1] // g.reach)))
        kind = "runs" if chosen[3] == 3 * S.PLAN_WORKERS and len(chosen[0]) == chosen[3] else f"{chosen[3]} slabs"
        print(f"{label}: {n} particles; sweep_plan: {kind}")
        base = a["velocity"][:n].copy()
        inv_mass = 1.0 / a["mass"][:n]
        dt = 2e-3

        def call(kernel, plan, threads):
            vel, ksum = base.copy(), np.zeros(n)
            partial = np.empty(max(plan[3], 1))

            def go():
                numba.set_num_threads(threads)
                kernel(*plan, threads, c.index, nl.count, nl.wall_count, c.fluid, c.unit, c.wall, c.wall_up, c.wall_sum,
                       c.wall_up_sum, c.wall_up_min, a["density"], sim.values["fluid.rest_density"], dt, False,
                       solver.factor, 1.0, a["mass"], inv_mass, 1.0 / dt, dt * dt, vel, ksum, partial)
            return go
        calls = 10 if n > 20000 else 200
        variants = {"2 threads, the plan, bands": call(S.dfsph_sweep, chosen, 2),
                    "2 threads, the plan, dealt": call(round_robin_sweep, chosen, 2),
                    "2 threads, the plan, dynamic": call(dynamic_sweep, chosen, 2),
                    "2 threads, z slabs, bands": call(S.dfsph_sweep, z_plan, 2),
                    "2 threads, y slabs, bands": call(S.dfsph_sweep, y_plan, 2),
                    "1 thread, the plan": call(S.dfsph_sweep, chosen, 1)}
        report(interleaved(variants, args.rounds, calls))
        numba.set_num_threads(2)


def main() -> None:
    sys.path.insert(0, str(__import__("pathlib").Path(__file__).parent))
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("density", "steps", "sweeps"))
    parser.add_argument("--at", type=float, nargs="*", default=None)
    parser.add_argument("--fountain", type=int, nargs="*", default=None)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--start", type=float, default=0.2)
    parser.add_argument("--end", type=float, default=0.85)
    args = parser.parse_args()
    if args.at is None:
        args.at = [0.1, 0.5, 0.95] if args.what == "density" else [0.1, 0.3, 0.5]
    if args.fountain is None:
        args.fountain = [5000, 9000] if args.what == "density" else [5000]
    {"density": density, "steps": steps, "sweeps": sweeps}[args.what](args)


if __name__ == "__main__":
    main()
