"""The step size's passes on the DFSPH fountain at CFL 0.8 with closing speeds (docs/speed.md,
*Twenty-sixth session*).

    python docs/experiments/timestep_pass.py work        # what the unseen-pair pass walks on one state
    python docs/experiments/timestep_pass.py alone       # that pass alone, 1 and 2 threads
    python docs/experiments/timestep_pass.py step        # in the step: the pass, the timestep stage, the step
    python docs/experiments/timestep_pass.py step --root /path/to/other/checkout

``--root``: run against the ``fountain_sim`` of another checkout (a ``git worktree`` of an earlier
commit; its ``simulation._unseen_step`` is called as that commit defines it), so that two trees can
be run in turn. The state is ``states.fountain()`` (the fountain after one lifetime) set to
``time.cfl`` 0.8 and ``time.dt_max`` 0.004, 30 steps on.

- ``work``: the particles faster than the pass's cut, the support multiple out to which their pairs are
  followed (d_min + 2 x the fastest speed x dt, as ``Simulation.choose_dt`` has it since the twenty-sixth
  session), the rows of cells within it, the rows whose lists hold particles, and the candidates.
- ``alone``: ``_unseen_step`` on that state, the best of five repeats of 300 calls, at 1 and 2 threads.
- ``step``: 600 steps (2 threads) with ``_unseen_step`` wrapped in a timer: its time, the ``timestep``
  stage (``choose_dt``) and the step, per step.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
import timeit
from pathlib import Path


def state(root: str | None):
    if root:
        sys.path.insert(0, root)
    sys.path.insert(0, str(Path(root or Path(__file__).parents[2]) / "docs" / "experiments"))
    import numba

    numba.set_num_threads(2)
    import states

    sim = states.fountain()
    sim.set("time.cfl", 0.8)
    sim.set("time.dt_max", 0.004)
    for _ in range(30):
        sim.step()
    return sim


def pass_arguments(sim):
    """The unseen-pair pass's arguments as ``choose_dt`` builds them on ``sim``'s next step (after the
    grid sort and the density pass; the velocities as they are)."""
    import numpy as np

    sim.update_neighbours()
    sim.compute_density()
    g, a, n = sim.grid, sim.pool.arrays, sim.pool.n
    h, cfl = sim.support, sim.values["time.cfl"]
    lone = max(sim.values["fluid.support_factor"] - 1.0 - cfl, cfl) * sim.spacing
    d_min, dt = h - lone, sim.dt
    fastest = float(np.linalg.norm(a["velocity"][:n], axis=1).max())
    v_cut = 0.5 * (h - d_min) / dt
    far = min(2.0 * h, (d_min + 2.0 * fastest * dt) * (1.0 + 1e-6))
    if hasattr(sim.walls, "row_slots"):
        return (a["position"], a["velocity"], n, g.cell, g.row_slots(), g.dims, g.lo, g.cell_size, g.reach, h,
                d_min, v_cut, far, sim.walls.position, sim.walls.row_slots, dt), far / h
    return (a["position"], a["velocity"], n, g.cell, g.span, g.dims, g.reach, h, d_min, v_cut, sim.walls.position,
            sim.walls.span, dt), 2.0  # before the twenty-sixth session: every pair within 2 h


def work(sim) -> None:
    import numpy as np

    from fountain_sim.sph.grid import slab_gap

    args, far_h = pass_arguments(sim)
    pos, vel, n, v_cut = args[0], args[1], args[2], args[11]
    g, h = sim.grid, sim.support
    far = far_h * h
    rows, walls = g.row_slots(), sim.walls
    d = g.dims
    ext = min(2 * g.reach, math.ceil(far / g.cell_size))
    fast = np.flatnonzero(np.linalg.norm(vel[:n], axis=1) > v_cut)
    tried = listed = fluid = wall = 0
    for i in fast:
        c = g.cell[i]
        cy, cz = (c // d[0]) % d[1], c // (d[0] * d[1])
        for z in range(max(cz - ext, 0), min(cz + ext + 1, d[2])):
            gz = slab_gap(pos[i, 2], z, g.lo[2], g.cell_size, d[2])
            for y in range(max(cy - ext, 0), min(cy + ext + 1, d[1])):
                gy = slab_gap(pos[i, 1], y, g.lo[1], g.cell_size, d[1])
                if gy * gy + gz * gz >= far * far:
                    continue
                tried += 1
                half = math.sqrt(far * far - gy * gy - gz * gz)
                for table, p, is_fluid in ((rows, pos, True), (walls.row_slots, walls.position, False)):
                    s, e = table[y + d[1] * z]
                    if s < e:
                        listed += 1
                        x = p[s:e, 0]
                        k = int(((x >= pos[i, 0] - half) & (x < pos[i, 0] + half)).sum())
                        fluid, wall = (fluid + k, wall) if is_fluid else (fluid, wall + k)
    print(f"{n} particles, {fast.size} faster than the cut {v_cut:.2f} m/s; pairs followed out to {far_h:.2f} h; "
          f"rows of cells within it {tried}, lists of them holding particles {listed} (fluid and wall); "
          f"candidates {fluid} fluid, {wall} wall")


def alone(sim) -> None:
    import numba

    import fountain_sim.sph.simulation as simulation

    args, far_h = pass_arguments(sim)
    for threads in (1, 2):
        numba.set_num_threads(threads)
        best = min(timeit.repeat(lambda: simulation._unseen_step(*args), number=300, repeat=5)) / 300
        print(f"_unseen_step alone, {threads} thread(s): {1e6 * best:.1f} us (step {simulation._unseen_step(*args):.6g} s,"
              f" pairs out to {far_h:.2f} h)")


def step(sim, root: str | None) -> None:
    import fountain_sim.sph.simulation as simulation

    spent = [0.0]
    inner = simulation._unseen_step

    def timed(*args):
        t0 = time.perf_counter()
        out = inner(*args)
        spent[0] += time.perf_counter() - t0
        return out

    simulation._unseen_step = timed
    stage = total = 0.0
    for _ in range(600):
        sim.step()
        stage += sim.stage_s.get("timestep", math.nan)
        total += sim.step_wall_s
    print(f"{root or 'this tree'}: _unseen_step {1e6 * spent[0] / 600:.0f} us, timestep stage "
          f"{1e6 * stage / 600:.0f} us, step {1e3 * total / 600:.3f} ms (per step, 600 steps, 2 threads)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=("work", "alone", "step"))
    ap.add_argument("--root", help="another checkout's root, whose fountain_sim to run")
    args = ap.parse_args()
    sim = state(args.root)
    import fountain_sim

    if args.root:
        assert fountain_sim.__file__.startswith(args.root), fountain_sim.__file__
    {"work": lambda: work(sim), "alone": lambda: alone(sim), "step": lambda: step(sim, args.root)}[args.what]()


if __name__ == "__main__":
    main()
