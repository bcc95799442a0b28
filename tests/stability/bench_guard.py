"""What the step guard costs: ms per step of built-in scenes with and without it, and the snapshot and
the checks alone. Prints numbers; asserts nothing (timing belongs in benchmarks, not tests).

    python tests/stability/bench_guard.py [steps]
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fountain_sim.sph import Scene, Simulation  # noqa: E402
from fountain_sim.sph.guard import Snapshot  # noqa: E402


def per_step_ms(fn, count: int) -> float:
    t0 = time.perf_counter()
    for _ in range(count):
        fn()
    return (time.perf_counter() - t0) / count * 1e3


def main(steps: int = 100) -> None:
    for name in ("fountain", "dam_break", "hydrostatic_tank"):
        sim = Simulation(Scene.load(name))
        guard = sim.guard
        sim.advance(0.02)
        # alternate, twice each, so a change in machine load shows as a spread, not as a difference
        plain = [per_step_ms(sim.solver.step, steps), 0.0]
        guarded = [per_step_ms(guard.step, steps), 0.0]
        plain[1], guarded[1] = per_step_ms(sim.solver.step, steps), per_step_ms(guard.step, steps)
        snap, pinned = Snapshot(), Snapshot(pinned=True)
        save = per_step_ms(lambda: snap.save(sim), steps)
        pin = per_step_ms(lambda: pinned.save(sim), steps)
        pinned.release()
        check = per_step_ms(guard.problem, steps)
        print(f"{name:17s} {sim.pool.n:6d} particles  ms/step: solver step {plain[0]:.2f} / {plain[1]:.2f}, "
              f"guarded {guarded[0]:.2f} / {guarded[1]:.2f}; snapshot copied {save:.3f}, pinned (the guard's) "
              f"{pin:.3f}, checks {check:.3f}")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 100)
