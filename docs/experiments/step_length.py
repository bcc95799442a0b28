"""What the length of a step does to DFSPH's pressure, and how long the fountain's steps can be
(docs/speed.md, *Twenty-fourth session*).

    python docs/experiments/step_length.py remainder [--spacing 0.06]   # the tank sampled three ways
    python docs/experiments/step_length.py cfl           # CFL 0.8 against 1.0: errors and invariants
    python docs/experiments/step_length.py solves        # what the fountain's solves leave at zero

``remainder``: the validation tank (DFSPH, 0.03 m or ``--spacing``, CFL 0.8: 3.07 ms steps at 0.03 m) read at each of its ten
samples over the last half of its 0.5 s, stepped three ways: ``step()`` until the sample time is
passed (no step shortened), ``advance()`` to it (the time left spread evenly, as the engine does now),
and full steps then ``advance()`` over the remainder alone (a step a fraction of the others, as
``advance`` took until the twenty-fourth session). Prints the pressure-profile error and, for the first
sample, the pressure over rho0 g (H - z) in five height bands.

``cfl``: the DFSPH tank, dam break and fountain (closing speeds) of the accuracy sweep at CFL 0.8 and
1.0; then the fountain at CFL 0.8 and 1.0 under the stability suite's invariants (density bound 0.2,
energy 2 %, the domain clamp), DFSPH at the scene's spacing for 3 s and at 0.05 m for 2 s, WCSPH at 0.05 m
for 1 s, with closing speeds and with the particle speed.

``solves``: on the DFSPH fountain after one lifetime (``states.fountain``), over 50 steps, the share of
particles whose stiffness each solve leaves above zero and of rows that hold one (the rows a correction
pass that skips zero rows would still walk); the density pass's slabs as y, z or x slabs would deal the
particles to two threads (the busiest thread's particles summed over the phases); the solves'
iteration counts over 1,000 steps.
"""
from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests" / "stability"))


def remainder(spacing: float) -> None:
    from fountain_sim.sph import Simulation
    from fountain_sim.validation import (TANK_DEPTH, RunConfig, default_duration, hydrostatic_pressure,
                                         pressure_profile_error, scene_for)

    duration = default_duration("hydrostatic")
    scene = scene_for("hydrostatic", RunConfig("dfsph", spacing=spacing, cfl=0.8))
    for mode in ("step", "advance", "remainder"):
        sim = Simulation(scene, seed=0)
        errors, bands, last = [], None, []
        for k in range(1, 11):
            t = duration * k / 10
            if mode == "advance":
                sim.advance(t - sim.time)
            else:
                while sim.time + (sim.dt if mode == "remainder" else 0.0) < t - 1e-12:
                    sim.step()
                if mode == "remainder" and t - sim.time > 1e-12:
                    sim.advance(t - sim.time)
            last.append(sim.dt)
            if k > 5:
                st = sim.state
                z, p = st.positions[:, 2], st.pressure
                errors.append(pressure_profile_error(z, p, TANK_DEPTH, 1000.0))
                if bands is None:
                    edges = np.linspace(z.min(), z.max(), 6)
                    band = np.digitize(z, edges[1:-1])
                    bands = [float(np.mean(p[band == b]) / np.mean(hydrostatic_pressure(z[band == b], TANK_DEPTH)))
                             for b in range(5)]
        print(f"{mode:9s}: p-profile error {np.mean(errors):.4f} (samples {' '.join(f'{e:.3f}' for e in errors)}); "
              f"the steps landing on them {1e3 * min(last[5:]):.2f}-{1e3 * max(last[5:]):.2f} ms; "
              f"p / rho0 g (H - z), bottom to top, at the first: {' '.join(f'{b:.2f}' for b in bands)}")


def cfl() -> None:
    from stability_cases import make, run
    from fountain_sim.sph.invariants import Invariants
    from fountain_sim.validation import RunConfig
    from fountain_sim.validation import run as validate

    for case, knobs in (("hydrostatic", {"spacing": 0.03}), ("dam_break", {"spacing": 0.025}),
                        ("fountain", {"step_speed": "closing"})):
        for factor in (0.8, 1.0):
            r = validate(case, RunConfig("dfsph", cfl=factor, **knobs))
            errors = ", ".join(f"{k} {v:.4g}" for k, v in r.errors.items() if isinstance(v, float))
            print(f"{case} DFSPH CFL {factor}: {errors}; {r.steps} steps")
    for factor in (0.8, 1.0):
        for speed in ("closing", "particle"):
            for solver, spacing, seconds in (("dfsph", None, 3.0), ("dfsph", 0.05, 2.0), ("wcsph", 0.05, 1.0)):
                overrides = {"time.cfl": factor, "time.dt_max": 0.005 * factor, "time.step_speed": speed}
                if spacing is not None:
                    overrides["fluid.spacing"] = spacing
                sim = make("fountain", solver, **overrides)
                inv = Invariants(sim, density_bound=0.2, rel_tol=0.02)
                where = f"{spacing} m" if spacing else "the scene's spacing"
                try:
                    steps = run(sim, seconds, inv)
                    print(f"fountain CFL {factor} {speed} {solver} at {where}: clean for {seconds} s, {steps} steps, "
                          f"{sim.stats()['rollbacks']} rollbacks")
                except AssertionError as e:
                    print(f"fountain CFL {factor} {speed} {solver} at {where}: {str(e).splitlines()[0]}")


def solves() -> None:
    import numba

    from states import fountain

    numba.set_num_threads(2)
    sim = fountain()
    shares = collections.defaultdict(list)
    for _ in range(50):
        sim.step()
        n, nl = sim.pool.n, sim.neighbours
        for name, k in (("constant-density", sim.solver.kappa), ("divergence", sim.solver.kappa_v)):
            on = k > 0.0  # the whole pool: a row may name a slot past n after the step's emission
            touched = on[:n].copy()
            for i in np.flatnonzero(~touched):
                touched[i] = on[nl.nbr[i, :nl.count[i]]].any()
            shares[name].append((on[:n].mean(), touched.mean()))
    for name, values in shares.items():
        on, touched = np.mean(values, axis=0)
        print(f"{name} solve: kappa > 0 on {100 * on:.1f} % of the particles, {100 * touched:.1f} % of the rows hold one")
    sim.update_neighbours()
    grid, n = sim.grid, sim.pool.n
    cell, dims = grid.cell[:n], grid.dims
    index = {"x": cell % dims[0], "y": (cell // dims[0]) % dims[1], "z": cell // (dims[0] * dims[1])}
    for axis, thick, phases in (("y", 2 * grid.reach, 3), ("z", grid.reach, 2), ("x", 2 * grid.reach, 3)):
        slab = index[axis] // thick
        busiest = sum(max(int(((slab % phases == phase) & ((slab // phases) % 2 == w)).sum()) for w in range(2))
                      for phase in range(phases))
        print(f"{axis} slabs: the busiest of two threads takes {busiest} of {n} particles ({n / busiest:.2f} x)")
    counts = collections.Counter()
    for _ in range(1000):
        sim.step()
        counts[(sim.solver.divergence_iterations, sim.solver.iterations)] += 1
    print("(divergence, constant-density) iterations over 1,000 steps:", dict(counts),
          f"{sim.pool.n} particles, {sim.neighbours.count[:sim.pool.n].mean():.1f} neighbours and "
          f"{sim.neighbours.wall_count[:sim.pool.n].mean():.1f} wall neighbours a particle")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("what", choices=("remainder", "cfl", "solves"))
    parser.add_argument("--spacing", type=float, default=0.03, help="the tank's spacing for remainder [m]")
    args = parser.parse_args()
    if args.what == "remainder":
        remainder(args.spacing)
    else:
        {"cfl": cfl, "solves": solves}[args.what]()


if __name__ == "__main__":
    main()
