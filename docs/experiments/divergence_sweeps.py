"""DFSPH's divergence solve by Gauss-Seidel sweeps on the peer dam break (``fountain_bench peers``' DFSPH
settings), whole runs in this process, alternating (docs/speed.md, *Twenty-eighth session*).

    python docs/experiments/divergence_sweeps.py [--threads 2] [--seconds 1.0] [--rounds 2]

``DFSPH._solve`` is replaced at run time so that, in a step whose constant-density solve sweeps, the
divergence solve sweeps too (``_gauss_seidel`` with ``divergence``), at its least two sweeps or at one;
the engine's solve (Jacobi iterations) in turn. Prints what ``overrides_ab.py`` prints of a run: seconds
per simulated second, steps, mean iterations (constant density + divergence), mean and worst compression
and the stages in ms a step.
"""
from __future__ import annotations

import argparse

import numba
import overrides_ab
from states import peer

from fountain_sim.sph.solvers import dfsph as S

ENGINE = S.DFSPH._solve
MODE: list = [None]  # None: the engine's solve; else the divergence solve's least sweeps


def solve(self, vel, dt, divergence, warm, tolerance, dt_last):
    if not (divergence and MODE[0] is not None and self.sweeping):
        return ENGINE(self, vel, dt, divergence, warm, tolerance, dt_last)
    sim, v, c, nl = self.sim, self.sim.values, self.pairs, self.sim.neighbours
    a = sim.pool.arrays
    fraction = self.WARM_START_FRACTION if v["dfsph.warm_start"] else 0.0
    rows = (sim.pool.n, c.index, nl.count, nl.wall_count, c.fluid, c.unit, c.wall, c.wall_up, c.wall_sum,
            c.wall_up_sum, c.wall_up_min, a["density"], v["fluid.rest_density"], dt, dt_last, True, self.factor)
    rest = (warm, fraction, tolerance, MODE[0], v["dfsph.max_iterations"], vel, self.ksum, self.k)
    starts, ends, first, slabs = self.plan
    return S._gauss_seidel(starts, ends, first, slabs, numba.get_num_threads(), *rows, a["mass"], self.inv_mass, *rest)


def run(mode, seconds: float) -> str:
    """``overrides_ab.run``'s whole run of the peer second with the divergence solve as ``mode`` says."""
    MODE[0] = mode
    name = "Jacobi (the engine)" if mode is None else f"sweeps, at least {mode}"
    return name + overrides_ab.run({}, seconds).removeprefix("{}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args()
    numba.set_num_threads(args.threads)
    S.DFSPH._solve = solve
    modes = (None, 2, 1)
    for mode in modes:  # compile
        MODE[0] = mode
        peer().step()
    for _ in range(args.rounds):
        for mode in modes:
            print(run(mode, args.seconds), flush=True)


if __name__ == "__main__":
    main()
