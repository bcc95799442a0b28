"""``fountain_bench throughput``: engine ms/step, particle-steps per second and the per-stage breakdown.

Each scene is rescaled to about the requested fluid particle count by its particle spacing
(count ~ spacing^-3), run a few steps to warm up, then timed over ``--steps`` steps. ``--target``
instead runs the issue's target case: WCSPH ``dam_break`` at 32,768 fluid particles (a / spacing =
32, support two spacings, walls included) for the first simulated second, and reports fluid
particle-steps per second averaged over it. Numbers are printed, never asserted: the machine is
shared and timings are noisy.
"""
from __future__ import annotations

import argparse
import time

STAGES = ("grid", "density", "forces", "pressure", "timestep", "integration", "boundary", "emission", "guard")


def scaled_scene(name: str, count: int):
    """The built-in scene with its spacing chosen for about ``count`` fluid particles."""
    from fountain_sim.sph import Scene, Simulation

    scene = Scene.load(name)
    n0 = Simulation(scene).stats()["alive"]
    if n0 == 0:  # nothing to scale (a spray-only scene): measured as it is
        return scene
    spacing = scene.values["fluid.spacing"] * (n0 / count) ** (1.0 / 3.0)
    overrides = {"fluid.spacing": spacing, "particles.max_count": int(count * 1.5) + 1000}
    if scene.has_emitter:  # keep the emitted share of the pool about what it is in the scene
        overrides["emitter.rate"] = scene.values["emitter.rate"] * count / n0
    return scene.with_overrides(overrides)


def measure(name: str, count: int, steps: int) -> dict:
    from fountain_sim.sph import Simulation

    scene = scaled_scene(name, count)
    t0 = time.perf_counter()
    sim = Simulation(scene)
    setup_s = time.perf_counter() - t0
    for _ in range(3):
        sim.step()
    stage = dict.fromkeys(STAGES, 0.0)
    particle_steps = 0
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(steps):
        particle_steps += sim.pool.n
        sim.step()
        for k, v in sim.stage_s.items():
            stage[k] = stage.get(k, 0.0) + v
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    s = sim.stats()
    return {"cpu_s": cpu, "wall_s": wall, "scene": name, "particles": s["alive"], "walls": s["boundary_particles"],
            "spacing": sim.spacing,
            "ms_per_step": 1e3 * wall / steps, "particle_steps_per_s": particle_steps / wall,
            "stage_ms": {k: 1e3 * v / steps for k, v in stage.items()}, "setup_s": setup_s, "dt": s["dt"]}


def target(seconds: float) -> dict:
    """WCSPH dam break, a/spacing = 32 (32,768 fluid particles), first ``seconds`` simulated."""
    from fountain_sim.sph import Scene, Simulation
    from fountain_sim.validation import step_or_fail

    scene = Scene.load("dam_break").with_overrides({"fluid.spacing": 0.5 / 32})
    sim = Simulation(scene)
    sim.step()  # compile-cache load and first sort outside the timing
    particle_steps = 0
    steps = 0
    stage = dict.fromkeys(STAGES, 0.0)
    t0, c0 = time.perf_counter(), time.process_time()
    while sim.time < seconds:
        particle_steps += sim.pool.n
        step_or_fail(sim)
        steps += 1
        for k, v in sim.stage_s.items():
            stage[k] = stage.get(k, 0.0) + v
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    s = sim.stats()
    return {"cpu_s": cpu, "particles": s["alive"], "walls": s["boundary_particles"], "steps": steps, "simulated_s": sim.time,
            "wall_s": wall, "mean_dt": sim.time / steps, "particle_steps_per_s": particle_steps / wall,
            "ms_per_step": 1e3 * wall / steps, "stage_ms": {k: 1e3 * v / steps for k, v in stage.items()},
            "clamp_count": s["clamp_count"], "density_error_max": s["density_error_max"]}


def _row(r: dict) -> str:
    stages = " ".join(f"{k}={r['stage_ms'].get(k, 0.0):.2f}" for k in STAGES)
    return (f"{r['scene']:<10} {r['particles']:>8d} {r['walls']:>8d} {r['ms_per_step']:>9.2f} "
            f"{r['particle_steps_per_s'] / 1e6:>8.3f} {r['cpu_s'] / r['wall_s']:>5.2f}  {stages}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="fountain_bench throughput", description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", default="dam_break,fountain", help="comma-separated built-in scenes")
    parser.add_argument("--sizes", default="10000,50000,200000", help="comma-separated fluid particle counts")
    parser.add_argument("--steps", type=int, default=20, help="timed steps per case")
    parser.add_argument("--target", action="store_true", help="run the 32k dam-break target case instead")
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated seconds for --target")
    parser.add_argument("--threads", type=int, default=0, help="numba threads (0: numba's default)")
    args = parser.parse_args(argv)

    import fountain_sim.sph  # noqa: F401  (sets the OpenMP wait policy before numba starts its threads)
    import numba

    if args.threads:
        numba.set_num_threads(args.threads)
    print(f"numba {numba.__version__}, {numba.get_num_threads()} threads, layer "
          f"{numba.config.THREADING_LAYER}")
    if args.target:
        r = target(args.seconds)
        print(f"dam_break WCSPH, {r['particles']} fluid + {r['walls']} wall particles, {r['steps']} steps over "
              f"{r['simulated_s']:.3f} s simulated (mean dt {1e3 * r['mean_dt']:.3f} ms), wall {r['wall_s']:.1f} s")
        print(f"  {r['ms_per_step']:.2f} ms/step, {r['particle_steps_per_s'] / 1e6:.3f} M fluid particle-steps/s "
              f"(target 1.2), clamp_count {r['clamp_count']}, density error max {r['density_error_max']:.4f}")
        print(f"  CPU {r['cpu_s']:.1f} s over wall {r['wall_s']:.1f} s: {r['cpu_s'] / r['wall_s']:.2f} cores in use "
              f"(other processes share the machine when this is below the thread count)")
        print("  per stage [ms/step]: " + " ".join(f"{k}={v:.2f}" for k, v in r["stage_ms"].items()))
        return 0
    sizes = [int(s) for s in args.sizes.split(",") if s]
    print("cores: CPU seconds used per wall second (2 on an idle 2-core machine with 2 threads; less means\n"
          "other processes took the cores and the wall-clock rates are pessimistic)")
    print(f"{'scene':<10} {'fluid':>8} {'walls':>8} {'ms/step':>9} {'Mp-st/s':>8} {'cores':>5}  per stage [ms/step]")
    for name in [s for s in args.scenes.split(",") if s]:
        for count in sizes:
            print(_row(measure(name, count, args.steps)), flush=True)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
