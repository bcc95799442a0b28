"""The real-time fountain's constant-density solve by each ``dfsph.sweep``, in this process, alternating
(docs/speed.md, *Twenty-seventh session*).

    python docs/experiments/sweep_modes.py 2500 4500 5000 [--threads 2] [--rounds 3] [--steps 200]
    python docs/experiments/sweep_modes.py --tank [--both-ways]

For each count (``fountain_bench realtime``'s: DFSPH, CFL 0.8, closing speeds) one simulation per mode
(jacobi, auto, gauss_seidel), each after one emitter lifetime; then, ``--rounds`` times, every count and
mode in turn over ``--steps`` steps: ms a step, the real-time factor, the solve's mean iterations (or
sweeps), the mean compression it left, the share of steps that swept and the pressure stage.

``--tank``: the accuracy sweep's hydrostatic tank (DFSPH, 0.06 and 0.0375 m at CFL 0.4, 0.06 m at CFL 0.8)
by each mode: its errors (the pressure-profile error in rho0 g H), steps and cost. ``--both-ways``
replaces ``auto``'s rule by one that also goes back (``DFSPH._sweeps`` replaced at run time): back to
Jacobi after sweeps that stopped at their least below half the tolerance, the first form of the rule.
"""
from __future__ import annotations

import argparse
import time

import numba
import numpy as np

MODES = ("jacobi", "auto", "gauss_seidel")


def both_ways(self) -> bool:
    """``auto`` going back: Jacobi again after sweeps that stopped at their least below half the tolerance."""
    v = self.sim.values
    least = v["dfsph.min_iterations"]
    if v["dfsph.sweep"] != "auto":
        return v["dfsph.sweep"] == "gauss_seidel"
    if not self.sweeping:
        return self.iterations > least
    return not (self.iterations <= least and self.density_error < 0.5 * v["dfsph.density_tolerance"])


def tank() -> None:
    from fountain_sim.validation import RunConfig, run

    for mode in MODES:
        for spacing, cfl in ((0.06, 0.4), (0.0375, 0.4), (0.06, 0.8)):
            r = run("hydrostatic", RunConfig("dfsph", spacing=spacing, cfl=cfl, sweep=mode))
            errors = ", ".join(f"{k} {v:.4g}" for k, v in r.errors.items())
            print(f"{mode:12s} {spacing} m, cfl {cfl}: {r.steps} steps, {r.wall_per_sim_s:.3f} s/s; {errors}", flush=True)


def main() -> None:
    from fountain_sim.bench.realtime import EMITTER_LIFETIME_S, fountain_with
    from fountain_sim.sph import Scene, Simulation

    p = argparse.ArgumentParser()
    p.add_argument("counts", type=int, nargs="*")
    p.add_argument("--tank", action="store_true")
    p.add_argument("--both-ways", action="store_true")
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--steps", type=int, default=200)
    args = p.parse_args()
    numba.set_num_threads(args.threads)
    if args.both_ways:
        from fountain_sim.sph.solvers.dfsph import DFSPH

        DFSPH._sweeps = both_ways
    if args.tank:
        tank()
        return
    sims = {}
    for count in args.counts:
        scene = Scene.load(str(fountain_with(count, "dfsph", 0.8, "closing")[0]))
        for mode in MODES:
            sim = Simulation(scene.with_overrides({"dfsph.sweep": mode}))
            sim.advance(EMITTER_LIFETIME_S)
            sims[count, mode] = sim
    for r in range(args.rounds):
        for count in args.counts:
            for mode in MODES:
                sim = sims[count, mode]
                iterations, swept, compression, pressure = [], [], [], 0.0
                t0, s0 = time.perf_counter(), sim.time
                for _ in range(args.steps):
                    sim.step()
                    iterations.append(sim.solver.iterations)
                    swept.append(sim.solver.sweeping)
                    compression.append(sim.solver.density_error)
                    pressure += sim.stage_s.get("pressure", 0.0)
                wall = time.perf_counter() - t0
                print(f"round {r} {count} ({sim.pool.n} particles) {mode:12s} {1e3 * wall / args.steps:.3f} ms a step, "
                      f"{(sim.time - s0) / wall:.3f} x real time, iterations {np.mean(iterations):.2f}, compression "
                      f"{100 * np.mean(compression):.4f} %, swept {np.mean(swept):.2f}, pressure stage "
                      f"{1e3 * pressure / args.steps:.3f} ms", flush=True)


if __name__ == "__main__":
    main()
