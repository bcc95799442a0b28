"""``fountain_bench peers``: our solvers against SPlisHSPlasH on its own dam break, back to back.

The case is SPlisHSPlasH's packaged dam break scaled to particle radius 0.015 m
(``fountain_sim/scenes/peers_dam_break.yaml``: 32,768 particles, 4 x 3 x 1.5 m box, support 0.06 m,
viscosity 0.01). The SPlisHSPlasH scene JSON is generated from that scene at run time (y-up, in
``build/peers/``, where SPlisHSPlasH also caches its boundary volume maps), so both sides run the same
geometry. Pairs: DFSPH at SPlisHSPlasH's packaged tolerance (mean density error 0.05 %, CFL time step)
and WCSPH at stiffness 50,000 Pa, gamma 7, fixed 0.5 ms step.

For each run: wall seconds per simulated second, ms per step, mean time step, particle-steps per
second, solver iterations per step, and the mean and worst over steps of the average density
compression (mean over particles of max(rho/rho0 - 1, 0), taken at each step's density pass),
then ours / theirs. Only the steps are timed (not scene set-up, compilation or volume-map builds).
``--rounds N`` alternates the two sides N times per pair (ours, theirs, ours, ...) and reports each
round's ratios and their median: the machines' speed drifts by up to 40 % within minutes, and a
ratio of two runs far apart in time carries that drift.

SPlisHSPlasH lives in a venv of its own (``launch_scripts/install_peers``, or ``--install``) and runs
in a child process of it (``--worker``), with the system ``libGLdispatch.so.0`` preloaded (its
wheel segfaults on import without it on Debian). Both sides get the same thread count.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from fountain_sim.bench.readme import rewrite_section

ROOT = Path(__file__).resolve().parents[2]
PEERS_VENV = ROOT / ".venv-peers"
CACHE = ROOT / "build" / "peers"
CASE = "peers_dam_break"
#: SPlisHSPlasH settings of the two pairs; ours are overrides of the case scene
PEER_METHOD = {"dfsph": 4, "wcsph": 0}
OURS = {
    # Gauss-Seidel sweeps: at this tolerance the constant-density solve needs more than its least
    # iterations, where they pay (2.1 sweeps against 4.9 Jacobi iterations; docs/speed.md, eleventh session)
    "dfsph": {"solver": "dfsph", "time.cfl": 0.4, "time.dt_max": 0.005, "dfsph.sweep": "gauss_seidel"},
    "wcsph": {},  # the case scene is the WCSPH pair as it stands
}
#: Our DFSPH tolerances: SPlisHSPlasH's packaged ones (maxError 0.05 %, maxErrorV 0.1 %, maxIterations 100;
#: its divergence error is mean(D rho/Dt / rho0) * dt, as ours); it measures 0.054 % mean compression. Ours
#: stops on the predicted compression and measured 0.039 % over this 1 s with Gauss-Seidel sweeps (2026-12-14,
#: 2 threads). With Jacobi iterations 0.05 % measured 0.060 %, and the loosest that stayed under the issue's
#: 0.05 % was 0.035 % (0.0476 %; 0.04 % gave 0.0518 %)
DFSPH_TOLERANCE = {"density_tolerance": 0.0005, "divergence_tolerance": 0.001, "max_iterations": 100}
COLUMNS = ("wall_per_sim_s", "ms_per_step", "mean_dt_ms", "particle_steps_per_s", "iterations",
           "compression_mean_pct", "compression_worst_pct")
README_INTRO = ("Each block below was written by the `fountain_bench` command it names; method, the load caveat "
                "and the hot spots: [docs/speed.md](docs/speed.md).\n")


# ------------------------------------------------------------------------------------------ the case
def case_scene(solver: str = "wcsph", n_side: int | None = None, seconds: float | None = None):
    """The peer case for one solver; ``n_side`` particles per block edge rescales the whole tank
    (the same proportions, the same spacing), for quick runs and the growth benchmark."""
    from fountain_sim.sph import Scene

    scene = Scene.load(CASE)
    if n_side is not None:
        scene = scene.with_overrides(_rescaled_geometry(scene, n_side))
    return scene.with_solver(solver, pair_overrides(solver))


def pair_overrides(solver: str) -> dict:
    """Our settings of one pair: its time step and, for DFSPH, SPlisHSPlasH's tolerances."""
    values = {k: v for k, v in OURS[solver].items() if "." in k}
    if solver == "dfsph":
        values.update({f"dfsph.{name}": val for name, val in DFSPH_TOLERANCE.items()})
    return values


def _rescaled_geometry(scene, n_side: int) -> dict:
    """Box, block, domain and pool of the case for an n_side^3 block, on the scene's lattice."""
    s = scene.values["fluid.spacing"]
    box = next(b for b in scene.boundaries if b["type"] == "box")
    block = scene.fluid_blocks[0]
    lo, hi = np.asarray(box["min"]), np.asarray(box["max"])
    blo, bhi = np.asarray(block["min"]), np.asarray(block["max"])
    n0 = int(round((bhi[0] - blo[0]) / s))
    k = n_side / n0
    snap = lambda v: np.round(np.asarray(v) / s) * s  # noqa: E731 - on the lattice
    offset = blo - lo                                 # two spacings off the left wall and the floor
    extent = np.maximum(snap((hi - lo) * k), n_side * s + 2 * offset)
    new_lo = snap(lo * k)
    new_lo[2] = lo[2]
    new_offset = offset.copy()
    new_offset[1] = snap((extent[1] - n_side * s) / 2)  # centred across the tank
    new_blo = new_lo + new_offset
    margin = np.asarray(scene.values["domain.min"]) - lo
    return {
        "boundaries": [{**box, "min": new_lo.tolist(), "max": (new_lo + extent).tolist()}],
        "fluid_blocks": [{**block, "min": new_blo.tolist(), "max": (new_blo + n_side * s).tolist()}],
        "domain.min": (new_lo + margin).tolist(),
        "domain.max": (new_lo + extent - margin).tolist(),
        "particles.max_count": n_side ** 3,
    }


def splash_scene(scene, solver: str, seconds: float) -> dict:
    """The SPlisHSPlasH scene (JSON mapping) of our case scene: its packaged DamBreakModel.json with
    our geometry turned y-up ((x, y, z) -> (x, z, -y)), radius half our spacing, ``stopAt`` set
    (a stopAt in the file wins over the command line)."""
    s = scene.values["fluid.spacing"]
    r = 0.5 * s
    box = next(b for b in scene.boundaries if b["type"] == "box")
    lo, hi = np.asarray(box["min"], float), np.asarray(box["max"], float)
    blo, bhi = np.asarray(scene.fluid_blocks[0]["min"], float), np.asarray(scene.fluid_blocks[0]["max"], float)
    up = lambda v: [float(v[0]), float(v[2]), float(-v[1])]  # noqa: E731 - z-up -> y-up
    centre, extent = up(0.5 * (lo + hi)), np.abs(up(hi - lo))
    config = {
        "particleRadius": r,
        "numberOfStepsPerRenderUpdate": 4,
        "simulationMethod": PEER_METHOD[solver],
        "gravitation": up(scene.values["gravity"]),
        "stopAt": float(seconds),
        "particleAttributes": "density;velocity",
        "boundaryHandlingMethod": 2,
        "enablePartioExport": False,
        "enableVTKExport": False,
    }
    if solver == "dfsph":
        config.update({"timeStepSize": 0.005, "cflMethod": 1, "cflFactor": 1, "cflMaxTimeStepSize": 0.005,
                       "DFSPH": {"minIterations": 2, "maxIterations": 100, "maxError": 0.05,
                                 "maxIterationsV": 100, "maxErrorV": 0.1, "enableDivergenceSolver": True}})
    else:
        dt = scene.values["time.dt_max"]
        config.update({"timeStepSize": dt, "cflMethod": 0, "cflMaxTimeStepSize": dt,
                       "WCSPH": {"stiffness": scene.values["fluid.stiffness"], "exponent": 7}})
    # SPlisHSPlasH samples a block [start, end] with (end - start) / (2 r) - 1 particles per edge,
    # the first at start + 2 r: [lo - r, hi + r] puts them exactly on our lattice centres.
    start = np.minimum(up(blo), up(bhi)) - r
    end = np.maximum(up(blo), up(bhi)) + r
    return {
        "Configuration": config,
        "Materials": [{"id": "Fluid", "density0": scene.values["fluid.rest_density"], "viscosityMethod": 1,
                       "Standard viscosity": {"viscosity": scene.values["fluid.viscosity"]}}],
        "RigidBodies": [{
            "geometryFile": str(PEERS_VENV / "bin" / "data" / "models" / "UnitBox.obj"),
            "translation": centre, "rotationAxis": [1, 0, 0], "rotationAngle": 0, "scale": extent.tolist(),
            "isDynamic": False, "isWall": True, "mapInvert": True, "mapThickness": 0.0,
            "mapResolution": [max(4, int(round(10 * e))) for e in extent],  # 10 cells/m, as packaged
        }],
        "FluidBlocks": [{"denseMode": 0, "start": start.tolist(), "end": end.tolist(),
                         "translation": [0, 0, 0], "scale": [1, 1, 1]}],
    }


# ------------------------------------------------------------------------------------------ our side
def run_ours(scene, seconds: float, threads: int) -> dict:
    """Step our Simulation for ``seconds`` simulated; times each step alone."""
    import numba

    from fountain_sim.sph import Simulation
    from fountain_sim.validation import step_or_fail

    numba.set_num_threads(threads)
    sim = Simulation(scene)
    sim.step()  # compile, or load the numba cache
    sim.reset()
    rho0 = scene.values["fluid.rest_density"]
    walls, dts, iters, comp = [], [], [], []
    stages: dict[str, float] = {}
    while sim.time < seconds - 1e-9:
        t0 = time.perf_counter()
        dt = step_or_fail(sim)
        walls.append(time.perf_counter() - t0)
        dts.append(dt)
        iters.append(_our_iterations(sim))
        comp.append(float(np.maximum(sim.state.density / rho0 - 1.0, 0.0).mean()))
        for stage, wall in sim.stage_s.items():
            stages[stage] = stages.get(stage, 0.0) + wall
    result = _summary("ours", sim.stats()["alive"], walls, dts, iters, comp)
    result["stages_ms"] = {k: 1e3 * v / len(walls) for k, v in stages.items()}
    return result


def _our_iterations(sim) -> str:
    """Pressure iterations, plus divergence iterations where the solver reports them."""
    v = getattr(sim.solver, "divergence_iterations", None)
    return f"{sim.solver.iterations}+{v}" if v is not None else str(sim.solver.iterations)


def _summary(who: str, particles: int, walls, dts, iters, comp) -> dict:
    wall = float(np.sum(walls))
    sim_s = float(np.sum(dts))
    steps = len(walls)
    parts = np.array([[float(x) for x in str(i).split("+")] for i in iters])
    iterations = "+".join(f"{m:.1f}" for m in parts.mean(axis=0))
    return {"who": who, "particles": int(particles), "steps": steps, "sim_s": sim_s, "wall_s": wall,
            "wall_per_sim_s": wall / sim_s, "ms_per_step": 1e3 * wall / steps, "mean_dt_ms": 1e3 * sim_s / steps,
            "particle_steps_per_s": particles * steps / wall, "iterations": iterations,
            "compression_mean_pct": 100 * float(np.mean(comp)), "compression_worst_pct": 100 * float(np.max(comp))}


# ------------------------------------------------------------------------------------------ the peer
def peer_python() -> Path:
    return PEERS_VENV / "bin" / "python"


def gl_preload() -> str:
    """Path of the system libGLdispatch.so.0 (``ldconfig -p``), '' when there is none."""
    try:
        out = subprocess.run(["ldconfig", "-p"], capture_output=True, text=True, check=False).stdout
    except OSError:
        return ""
    for line in out.splitlines():
        if "libGLdispatch.so.0" in line and "x86-64" in line:
            return line.rsplit("=>", 1)[-1].strip()
    return ""


def run_peer(scene, solver: str, seconds: float, threads: int) -> dict:
    """Run SPlisHSPlasH on the case in a child process of .venv-peers; its log goes to build/peers/."""
    CACHE.mkdir(parents=True, exist_ok=True)
    tag = f"{solver}_{scene.values['particles.max_count']}"
    scene_path = CACHE / f"dam_break_{tag}.json"
    scene_path.write_text(json.dumps(splash_scene(scene, solver, seconds), indent=1))
    result_path = CACHE / f"result_{tag}.json"
    result_path.unlink(missing_ok=True)
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), LD_PRELOAD=gl_preload(), PYTHONPATH=str(ROOT))
    log_path = CACHE / f"splash_{tag}.log"
    with open(log_path, "w") as log:
        rc = subprocess.run([str(peer_python()), "-m", "fountain_sim.bench.peers", "--worker", str(scene_path),
                             str(result_path)], env=env, stdout=log, stderr=subprocess.STDOUT, cwd=str(CACHE)).returncode
    if rc != 0 or not result_path.exists():
        tail = log_path.read_text(errors="replace").splitlines()[-5:]
        raise RuntimeError(f"SPlisHSPlasH exited {rc}; log {log_path}: " + " | ".join(tail))
    result = json.loads(result_path.read_text())
    result["log"] = str(log_path)
    log = log_path.read_text(errors="replace")
    result["simstep_ms"] = _simstep_ms(log)
    result["stages_ms"] = {k: v for k, v in _peer_stages(log).items() if k != "SimStep"}
    return result


def _simstep_ms(log: str) -> float:
    """SPlisHSPlasH's own 'Average time: SimStep' [ms] (a cross-check of the callback timing)."""
    return _peer_stages(log).get("SimStep", math.nan)


def _peer_stages(log: str) -> dict[str, float]:
    """SPlisHSPlasH's timing log: stage name -> average ms per call ('Average time: NAME: X ms')."""
    return {m.group(1): float(m.group(2)) for m in re.finditer(r"Average time: ([^:]+): ([0-9.eE+-]+) ms", log)}


def _worker(scene_path: str, result_path: str) -> int:
    """Inside .venv-peers: run the scene with pysplishsplash's Python API, timing each step between
    time-step callbacks (the callback's own work excluded), and write the summary as JSON."""
    import pysplishsplash as sph

    base = sph.Exec.SimulatorBase()
    out_dir = str(Path(scene_path).parent / "output")
    base.init(sceneFile=str(Path(scene_path).resolve()), outputDir=out_dir, useGui=False, initialPause=False)
    walls, dts, iters, comp = [], [], [], []
    marks = {"end": None, "particles": 0, "init_s": None, "t0": time.perf_counter()}

    def after_step():
        start = time.perf_counter()
        sim = sph.Simulation.getCurrent()
        tm = sph.TimeManager.getCurrent()
        fm = sim.getFluidModel(0)
        ts = sim.getTimeStep()
        n = fm.numActiveParticles()
        if marks["end"] is None:
            marks["init_s"] = start - marks["t0"]  # set-up (volume maps) and the first step
        else:
            walls.append(start - marks["end"])
            dts.append(tm.getTimeStepSize())
            if isinstance(ts, sph.TimeStepDFSPH):
                iters.append(f"{ts.getValueInt(ts.SOLVER_ITERATIONS)}+{ts.getValueInt(ts.SOLVER_ITERATIONS_V)}")
            else:
                iters.append("1")
            rho = np.asarray(fm.getFieldBuffer("density"))[:n]
            comp.append(float(np.maximum(rho / fm.getDensity0() - 1.0, 0.0).mean()))
        marks["particles"] = n
        marks["end"] = time.perf_counter()

    base.setTimeStepCB(after_step)
    base.run()
    result = _summary("SPlisHSPlasH", marks["particles"], walls, dts, iters, comp)
    result["init_s"] = marks["init_s"]
    Path(result_path).write_text(json.dumps(result))
    return 0


# ------------------------------------------------------------------------------------------ output
def cpu_text() -> str:
    """The processor as /proc/cpuinfo names it, with its family and model (a virtual machine's name can be
    as short as "AMD EPYC"), and the core count: the machines these benches run on differ between
    sessions, and the same code ran the peer case about half as fast on one as on another
    (docs/speed.md, eighteenth session), so every report names its machine."""
    fields = {}
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            key, _, value = line.partition(":")
            fields.setdefault(key.strip(), value.strip())
            if not line.strip():
                break  # the first processor's block is enough
    except OSError:
        pass
    name = fields.get("model name") or platform.processor() or platform.machine()
    detail = f", family {fields['cpu family']} model {fields['model']}" if "cpu family" in fields else ""
    return f"{os.cpu_count()} cores of {name}{detail}"


def load_line(when: str = "") -> str:
    """The load average (``when``: e.g. " at the end"), and numba's threading layer (ours; SPlisHSPlasH
    runs OpenMP)."""
    import numba

    from fountain_sim.sph.simulation import wakeups_are_slow

    wakeups_are_slow()  # starts the layer if no parallel loop ran yet
    one, five, _ = os.getloadavg()
    return (f"load average{when} {one:.2f} (1 min), {five:.2f} (5 min) on {cpu_text()}, "
            f"numba threading layer {numba.threading_layer()}")


def middle_round(runs: list[dict], key: str) -> dict:
    """The round whose ``key`` is the median of the rounds' (the lower middle one of an even number):
    the round ``fountain_bench scaling`` and ``realtime`` report for a size or count run several times."""
    return sorted(runs, key=lambda r: r[key])[(len(runs) - 1) // 2]


def at_least_one(text: str) -> int:
    """An argparse type: a whole number of at least 1 (``--rounds``, ``--threads``), with an error that
    says so."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed: a whole number of at least 1")
    return value


def joined(values, digits: int) -> str:
    """Each round's value, ``0.991 / 0.997 / 1.001`` (the rounds' spread, as the README gives it)."""
    return " / ".join(f"{v:.{digits}f}" for v in values)


def threads_text(count: int) -> str:
    """``1 thread``, ``2 threads``."""
    return f"{count} thread" + ("" if count == 1 else "s")


TABLE_HEAD = ["| run | particles | wall s/sim s | ms/step | mean dt ms | particle-steps/s | iterations | "
              "compression mean % | worst % | load |", "|---|---|---|---|---|---|---|---|---|---|"]


def table_row(r: dict) -> str:
    """One run as a table row; ``load`` is the 1-minute load average when the run started."""
    if "error" in r:
        return f"| {r['label']} | {r['error']} |" + " |" * 8
    return (f"| {r['label']} | {r['particles']} | {r['wall_per_sim_s']:.2f} | {r['ms_per_step']:.1f} | "
            f"{r['mean_dt_ms']:.3f} | {r['particle_steps_per_s']:.3g} | {r['iterations']} | "
            f"{r['compression_mean_pct']:.4f} | {r['compression_worst_pct']:.4f} | {r['load']:.1f} |")


RATIOS = (("wall per simulated second", "wall_per_sim_s"), ("particle-steps/s", "particle_steps_per_s"),
          ("ms/step", "ms_per_step"))


def ratio_values(ours: dict, theirs: dict) -> dict[str, float] | None:
    """ours / theirs of each RATIOS quantity, None where a side did not run."""
    if "error" in ours or "error" in theirs:
        return None
    return {key: ours[key] / theirs[key] for _, key in RATIOS}


def ratios(ours: dict, theirs: dict, solver: str) -> str:
    values = ratio_values(ours, theirs)
    if values is None:
        return f"{solver}: no ratio (a side did not run)"
    return f"{solver}: " + ", ".join(f"{name} ours/theirs = {values[key]:.2f}" for name, key in RATIOS)


def round_summary(solver: str, rounds: list[dict | None]) -> str:
    """Each round's ratios and their medians, for ``--rounds`` > 1."""
    done = [r for r in rounds if r is not None]
    if not done:
        return f"{solver}: no ratio in any of {len(rounds)} rounds"
    parts = [f"{name} ours/theirs " + joined((r[key] for r in done), 2)
             + f" (median {float(np.median([r[key] for r in done])):.2f})" for name, key in RATIOS]
    return f"{solver} over {len(done)} of {len(rounds)} rounds: " + "; ".join(parts)


def update_readme(name: str, lines: list[str], readme: Path = ROOT / "README.md") -> None:
    """Replace this command's block inside the README's speed section (blocks of other commands stay)."""
    start, stop = f"<!-- {name} -->\n", f"<!-- /{name} -->\n"
    block = start + "\n".join(lines).rstrip() + "\n" + stop

    def edit(body: str) -> str:
        if start in body and stop in body:
            body = body[:body.index(start)] + block + body[body.index(stop) + len(stop):]
        else:
            body = "" if body.strip().startswith("*Not yet generated") else body
            body = (body.rstrip() + "\n\n" if body.strip() else "") + block
        return body if README_INTRO in body else README_INTRO + "\n" + body

    rewrite_section(readme, "speed", edit)


# ------------------------------------------------------------------------------------------ main
def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fountain_bench peers", description=__doc__.splitlines()[0])
    parser.add_argument("--solvers", nargs="+", default=["dfsph", "wcsph"], choices=sorted(PEER_METHOD))
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated seconds (default 1.0)")
    parser.add_argument("--threads", type=at_least_one, default=2, help="threads of both sides (default 2)")
    parser.add_argument("--quick", action="store_true", help="a 10^3 block for 0.02 s (smoke test)")
    parser.add_argument("--rounds", type=at_least_one, default=1, help="alternate the two sides this many times per "
                        "pair and report each round's ratios and their median (default 1)")
    parser.add_argument("--install", action="store_true", help="install SPlisHSPlasH first (launch_scripts/install_peers)")
    parser.add_argument("--no-peer", action="store_true", help="our side only")
    parser.add_argument("--cfl", type=float, help="our DFSPH's time.cfl instead of 0.4 (SPlisHSPlasH keeps its "
                        "packaged CFL step): what a longer step costs in iterations and compression")
    parser.add_argument("--readme", action="store_true", help="write the table into README.md's speed section")
    parser.add_argument("--worker", nargs=2, metavar=("SCENE", "RESULT"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        return _worker(*args.worker)
    os.environ["OMP_NUM_THREADS"] = str(args.threads)
    if args.install:
        rc = subprocess.run([str(ROOT / "launch_scripts" / "install_peers")]).returncode
        if rc != 0:
            print("fountain_bench peers: install_peers failed", file=sys.stderr)
            return rc
    n_side, seconds = (10, 0.02) if args.quick else (None, args.seconds)
    have_peer = peer_python().exists() and not args.no_peer
    from fountain_sim.sph.solvers import SOLVERS

    our_cfl = f", our DFSPH at cfl {args.cfl:g}" if args.cfl is not None else ""
    print(f"fountain_bench peers: {CASE}{' (quick: 10^3 block)' if args.quick else ''}, {seconds:g} s simulated, "
          f"{threads_text(args.threads)}{our_cfl}; {load_line()}")
    if not have_peer and not args.no_peer:
        print("SPlisHSPlasH: not installed (launch_scripts/install_peers, or pass --install); our side only")
    print("\n".join(TABLE_HEAD), flush=True)
    rows, notes = [], []

    def record(row: dict) -> dict:
        rows.append(row)
        print(table_row(row), flush=True)
        return row

    for solver in args.solvers:
        scene = case_scene(solver if solver in SOLVERS else "wcsph", n_side)
        if args.cfl is not None and solver == "dfsph":
            scene = scene.with_overrides({"time.cfl": args.cfl})
        per_round = []
        for k in range(args.rounds):
            tag = f" ({k + 1}/{args.rounds})" if args.rounds > 1 else ""
            load = os.getloadavg()[0]
            if solver in SOLVERS:
                try:
                    ours = record({"label": f"ours {solver}{tag}", "load": load,
                                   **run_ours(scene, seconds, args.threads)})
                except RuntimeError as e:  # the step guard paused the run
                    ours = record({"label": f"ours {solver}{tag}", "error": str(e)})
            else:
                ours = record({"label": f"ours {solver}{tag}",
                               "error": f"no {solver!r} solver (have: {', '.join(SOLVERS)})"})
            if not have_peer:
                continue
            load = os.getloadavg()[0]
            try:
                peer = record({"label": f"SPlisHSPlasH {solver}{tag}", "load": load,
                               **run_peer(scene, solver, seconds, args.threads)})
                notes.append(f"SPlisHSPlasH {solver}{tag}: set-up and first step {peer['init_s']:.1f} s (untimed), "
                             f"its own SimStep average {peer['simstep_ms']:.1f} ms")
            except RuntimeError as e:
                peer = record({"label": f"SPlisHSPlasH {solver}{tag}", "error": str(e)})
            notes.append(ratios(ours, peer, solver + tag))
            per_round.append(ratio_values(ours, peer))
        if args.rounds > 1 and have_peer:
            notes.append(round_summary(solver, per_round))
    for r in rows:  # with --rounds, the first round's stages stand for all
        if "stages_ms" in r and (args.rounds == 1 or f"(1/{args.rounds})" in r["label"]):
            notes.append(f"{r['label']} stages, ms per step (per call for SPlisHSPlasH): "
                         + ", ".join(f"{k} {v:.1f}" for k, v in r["stages_ms"].items() if v >= 0.05))
    for note in notes:
        print(note)
    print(f"after the runs: {load_line()}")
    if args.readme:
        cmd = ("fountain_bench peers " + " ".join(argv)).strip()
        cfl = f"-cfl{args.cfl:g}" if args.cfl is not None else ""
        update_readme(f"peers-t{args.threads}{cfl}", [f"**Against SPlisHSPlasH 2.19** (`{cmd}`; its dam break at radius 0.015 m, "
                                f"{seconds:g} s simulated, {threads_text(args.threads)}{our_cfl}; {load_line(' at the end')}; "
                                "the load column is the 1-minute load average as each run started):", ""]
                      + TABLE_HEAD + [table_row(r) for r in rows] + [""] + [f"- {n}" for n in notes])
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
