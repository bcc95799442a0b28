"""The peer dam break (``fountain_bench peers``' DFSPH settings) with scene overrides, whole runs in this
process, alternating (docs/speed.md, *Twenty-first session*).

    python docs/experiments/overrides_ab.py THREADS SECONDS '{}' '{"dfsph.divergence_solve": false}' ...

Each JSON argument is a set of scene overrides (``{}``: the settings as they are). Every variant runs
once untimed (so numba's compiles are not counted), then the variants in turn, twice: seconds per
simulated second, steps, mean iterations (constant density + divergence), mean and worst compression,
and the stages in ms per step.
"""
from __future__ import annotations

import json
import sys
import time

import numba
import numpy as np
from states import peer


def run(overrides: dict, seconds: float) -> str:
    sim = peer(overrides)
    iterations, divergence, compression, stages, steps = [], [], [], {}, 0
    t0 = time.perf_counter()
    while sim.time < seconds:
        sim.step()
        steps += 1
        iterations.append(sim.solver.iterations)
        divergence.append(sim.solver.divergence_iterations)
        compression.append(sim.stats()["density_error_mean"])
        for k, v in sim.stage_s.items():
            stages[k] = stages.get(k, 0.0) + v
    wall = time.perf_counter() - t0
    return (f"{overrides}: {wall / sim.time:.2f} s per simulated s, {steps} steps, iterations "
            f"{np.mean(iterations):.2f} + {np.mean(divergence):.2f}, compression {100 * np.mean(compression):.4f} % "
            f"(worst {100 * np.max(compression):.4f} %); ms per step: "
            + " ".join(f"{k} {1e3 * v / steps:.1f}" for k, v in stages.items()))


def main() -> None:
    numba.set_num_threads(int(sys.argv[1]))
    seconds = float(sys.argv[2])
    variants = [json.loads(a) for a in sys.argv[3:]]
    for overrides in variants:
        peer(overrides).step()  # compile
    for _ in range(2):
        for overrides in variants:
            print(run(overrides, seconds), flush=True)


if __name__ == "__main__":
    main()
