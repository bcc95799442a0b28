"""``fountain_bench accuracy``: what accuracy costs in time.

Sweeps solver x particle spacing x time-step factor (CFL) x kernel (and WCSPH stiffness, and the walls'
no-tunnelling gap) over the validation cases of ``fountain_sim.validation``, each run measured for its
errors against the case's reference and for its cost. The full spacing series runs for each solver; the
time-step factor, kernel, stiffness and gap are varied one at a time around a base spacing (a full product
would cost many times the 10-minute budget for little more insight). Writes to ``--out DIR``: ``accuracy.csv`` (every
run), ``accuracy.md`` (table, convergence orders, reading) and ``accuracy.png`` (error against cost
per case, Pareto front marked). ``--readme`` also puts the Markdown into README.md between the
accuracy markers and the plot into docs/images/accuracy.png.
"""
from __future__ import annotations

import argparse
import csv
import datetime as _dt
import math
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from fountain_sim.bench.peers import cpu_text
from fountain_sim.bench.readme import rewrite_section
from fountain_sim.sph.pairs import DEFAULT_ENTRIES, ENTRY_TYPES
from fountain_sim.validation import DAM_A, KNOBS, G, RunConfig, convergence_order, martin_moyce, run

#: the error each case is plotted and ranked by
PRIMARY = {"hydrostatic": "density_error_mean", "hydrostatic_profile": "pressure_profile_error",
           "dam_break": "front_rms_error", "jet": "apex_error", "fountain": "apex_error"}
REPO = Path(__file__).resolve().parents[2]
#: the error a knob is priced by in the reading, per case, and its name there
PRICED = {"hydrostatic": ("pressure_profile_error", "tank p-profile error"),
          "dam_break": ("front_rms_error", "dam-break front RMS"),
          "fountain": ("apex_error", "fountain storey-apex error")}
#: DFSPH's pair-row entries other than its default 16-bit fixed point (``dfsph.pair_rows``)
PAIR_ROWS = tuple(entries for entries in ENTRY_TYPES if entries != DEFAULT_ENTRIES)


def sweep(quick: bool) -> list[tuple[str, RunConfig]]:
    """The runs: (case, config) in cheap-to-expensive order within each case."""
    runs: list[tuple[str, RunConfig]] = []
    solvers = ("wcsph", "dfsph")
    if quick:
        for solver in solvers:
            for s in (0.06, 0.05):
                runs.append(("hydrostatic", RunConfig(solver, spacing=s, cfl=0.4)))
            for k in (5, 10):
                runs.append(("dam_break", RunConfig(solver, spacing=DAM_A / k, cfl=0.4)))
        runs.append(("hydrostatic", RunConfig("dfsph", spacing=0.06, cfl=0.4, pair_rows="float64")))
        runs += [("jet", RunConfig("none", cfl=c)) for c in (0.2, 0.8)]
        runs.append(("fountain", RunConfig("dfsph", spacing=0.04, cfl=0.4, duration=0.3)))
        return runs
    base_tank, base_dam = 0.03, DAM_A / 10
    for solver in solvers:
        for s in (0.06, 0.05, 0.0375, 0.03, 0.025):
            runs.append(("hydrostatic", RunConfig(solver, spacing=s, cfl=0.4)))
        runs += [("hydrostatic", RunConfig(solver, spacing=base_tank, cfl=c)) for c in (0.2, 0.8)]
        runs.append(("hydrostatic", RunConfig(solver, spacing=base_tank, cfl=0.4, kernel="wendland")))
        runs.append(("hydrostatic", RunConfig(solver, spacing=base_tank, cfl=0.4, wall_gap=0.0)))
    runs.append(("hydrostatic", RunConfig("dfsph", spacing=base_tank, cfl=0.4, sweep="gauss_seidel")))
    runs += [("hydrostatic", RunConfig("dfsph", spacing=base_tank, cfl=0.4, pair_rows=p)) for p in PAIR_ROWS]
    runs += [("hydrostatic", RunConfig("wcsph", spacing=base_tank, cfl=0.4, stiffness=b)) for b in (21250.0, 340000.0)]
    for solver in solvers:
        for k in (5, 10, 15, 20):
            runs.append(("dam_break", RunConfig(solver, spacing=DAM_A / k, cfl=0.4)))
        runs += [("dam_break", RunConfig(solver, spacing=base_dam, cfl=c)) for c in (0.2, 0.8)]
        runs.append(("dam_break", RunConfig(solver, spacing=base_dam, cfl=0.4, kernel="wendland")))
        runs.append(("dam_break", RunConfig(solver, spacing=base_dam, cfl=0.4, wall_gap=0.0)))
    runs.append(("dam_break", RunConfig("dfsph", spacing=base_dam, cfl=0.4, sweep="gauss_seidel")))
    runs += [("dam_break", RunConfig("dfsph", spacing=base_dam, cfl=0.4, pair_rows=p)) for p in PAIR_ROWS]
    runs += [("dam_break", RunConfig(solver, spacing=base_dam, cfl=0.4, step_speed="closing")) for solver in solvers]
    runs += [("dam_break", RunConfig("wcsph", spacing=base_dam, cfl=0.4, stiffness=b)) for b in (35000.0, 560000.0)]
    runs += [("jet", RunConfig("none", cfl=c)) for c in (0.1, 0.2, 0.4, 0.8)]
    for solver in solvers:
        runs.append(("fountain", RunConfig(solver, cfl=0.4)))
        runs.append(("fountain", RunConfig(solver, spacing=0.04, cfl=0.4)))
    runs += [("fountain", RunConfig("dfsph", cfl=c, step_speed="closing")) for c in (0.4, 0.8)]
    return runs


def _progress(done: int, total: int, label: str, started: float) -> None:
    width = 30
    fill = int(width * done / total)
    elapsed = time.perf_counter() - started
    eta = f" ETA {elapsed / done * (total - done):4.0f}s" if done else ""
    sys.stderr.write(f"\r[{'#' * fill}{'.' * (width - fill)}] {done}/{total} {elapsed:5.0f}s{eta}  {label[:48]:<48}")
    sys.stderr.flush()
    if done == total:
        sys.stderr.write("\n")


def warm_up(runs) -> None:
    """Run each (case, solver) once for a few steps, untimed, so no run pays for loading or compiling
    the numba kernels (they are cached on disk, but the first call in a process still loads them)."""
    for case, solver in dict.fromkeys((case, config.solver) for case, config in runs):
        spacing = None if case == "jet" else {"dam_break": DAM_A / 5}.get(case, 0.06)
        run(case, RunConfig(solver, spacing=spacing, duration=0.005))


def run_sweep(runs, progress: bool = True) -> list:
    warm_up(runs)
    results = []
    started = time.perf_counter()
    for k, (case, config) in enumerate(runs):
        if progress:
            _progress(k, len(runs), f"{case} {config.label()}", started)
        results.append(run(case, config))
    if progress:
        _progress(len(runs), len(runs), "done", started)
    return results


# ---------------------------------------------------------------------------------- outputs
#: the settings of a run, as the CSV and the table give them
SETTING_COLUMNS = ("case", "solver", "spacing", "cfl") + KNOBS
COLUMNS = SETTING_COLUMNS + (
    "density_error_mean", "density_error_max", "pressure_profile_error", "front_rms_error", "apex_error",
    "mass_balance_error", "wall_per_sim_s", "ms_per_step", "particle_steps_per_s", "steps", "solver_iterations",
    "particles", "wall_s", "simulated_s")
#: the measured columns of the README's table, with their headers
TABLE_COLUMNS = {"density_error_mean": "density err mean", "density_error_max": "density err max",
                 "pressure_profile_error": "p-profile err", "front_rms_error": "front RMS [a]",
                 "apex_error": "apex err", "wall_per_sim_s": "s/s", "ms_per_step": "ms/step",
                 "particle_steps_per_s": "particle-steps/s", "steps": "steps", "solver_iterations": "iterations"}


def write_csv(results, path: Path) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in results:
            w.writerow({k: ("" if v is None else v) for k, v in r.row().items()})


def _fmt(v) -> str:
    if v is None or v == "":
        return ""
    if isinstance(v, str):
        return v
    if isinstance(v, float) and not math.isfinite(v):
        return "n/a"
    if isinstance(v, int):
        return str(v)
    return f"{v:.3g}"


def pareto(points: list[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats on both cost and error (lower is better)."""
    front = []
    for i, (c, e) in enumerate(points):
        if not (math.isfinite(c) and math.isfinite(e)):
            continue
        if not any((c2 <= c and e2 <= e and (c2 < c or e2 < e)) for j, (c2, e2) in enumerate(points)
                   if j != i and math.isfinite(c2) and math.isfinite(e2)):
            front.append(i)
    return sorted(front, key=lambda i: points[i][0])


def _panels(results):
    """(title, error key, results of that case) for each plotted panel."""
    out = []
    for case, key in PRIMARY.items():
        name = "hydrostatic" if case.startswith("hydrostatic") else case
        rs = [r for r in results if r.case == name and math.isfinite(r.errors.get(key, math.nan))]
        if rs:
            out.append((f"{name}: {key}", key, rs))
    return out


def write_plot(results, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = _panels(results)
    cols = 3
    rows = max(1, math.ceil(len(panels) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.0 * rows), squeeze=False)
    colours = {"wcsph": "tab:blue", "dfsph": "tab:orange", "none": "tab:green"}
    for ax, (title, key, rs) in zip(axes.flat, panels):
        pts = [(r.wall_per_sim_s, r.errors[key]) for r in rs]
        for r, (c, e) in zip(rs, pts):
            ax.scatter(c, max(e, 1e-12), color=colours.get(r.config.solver, "k"), s=28, zorder=3)
        front = pareto(pts)
        ax.plot([pts[i][0] for i in front], [max(pts[i][1], 1e-12) for i in front], "k--", lw=1, zorder=2)
        ax.scatter([pts[i][0] for i in front], [max(pts[i][1], 1e-12) for i in front], s=90, facecolors="none",
                   edgecolors="k", zorder=4, label="Pareto front")
        ax.set_xscale("log")
        if all(e > 0 for _, e in pts):
            ax.set_yscale("log")
        ax.set_xlabel("wall seconds per simulated second")
        ax.set_ylabel(key)
        ax.set_title(title, fontsize=10)
        for solver, colour in colours.items():
            if any(r.config.solver == solver for r in rs):
                ax.scatter([], [], color=colour, label=solver)
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _at_defaults(config) -> bool:
    """Whether a run keeps the case's value of every knob varied one at a time (``validation.KNOBS``)."""
    return all(getattr(config, knob) is None for knob in KNOBS)


def _series(results, case: str, solver: str) -> list:
    """The spacing series of a case and solver (CFL 0.4, cubic kernel, default stiffness), coarse first."""
    rs = [r for r in results if r.case == case and r.config.solver == solver and r.config.cfl == 0.4
          and _at_defaults(r.config) and r.config.spacing is not None]
    return sorted(rs, key=lambda r: -r.config.spacing)


def front_changes(series) -> list[tuple[float, float]]:
    """(spacing, RMS change of Z(T) to the next finer run) on the Martin & Moyce instants: the
    numerical error of the front by successive refinement, free of the model's own deviation."""
    data = martin_moyce()
    out = []
    for a, b in zip(series, series[1:]):
        fa, fb = (np.interp(data[:, 0], np.asarray(r.extra["times"]) * math.sqrt(2 * G / DAM_A),
                            np.asarray(r.extra["fronts"]) / DAM_A, right=np.nan) for r in (a, b))
        ok = np.isfinite(fa) & np.isfinite(fb)
        out.append((a.config.spacing, float(np.sqrt(np.mean((fa[ok] - fb[ok]) ** 2)))))
    return out


def _orders(results) -> list[str]:
    """Estimated convergence orders from the spacing series."""
    lines = []
    for case, key in (("hydrostatic", "pressure_profile_error"), ("hydrostatic", "density_error_mean"),
                      ("dam_break", "front_rms_error")):
        for solver in ("wcsph", "dfsph"):
            rs = _series(results, case, solver)
            if len(rs) >= 2:
                order = convergence_order([r.config.spacing for r in rs], [r.errors[key] for r in rs])
                errs = ", ".join(f"{_fmt(r.errors[key])} @ {r.config.spacing:.3g} m" for r in rs)
                lines.append(f"| {case} | {key} | {solver} | {_fmt(order)} | {errs} |")
    for solver in ("wcsph", "dfsph"):
        changes = front_changes(_series(results, "dam_break", solver))
        if len(changes) >= 2:
            order = convergence_order([s for s, _ in changes], [c for _, c in changes])
            errs = ", ".join(f"{_fmt(c)} @ {s:.3g} m" for s, c in changes)
            lines.append(f"| dam_break | front change to the next finer run [a] | {solver} | {_fmt(order)} | {errs} |")
    return lines


def _knob_prices(results, knob: str, value, with_: str, without: str) -> list[str]:
    """Each run with the knob (a ``RunConfig`` field) at ``value`` against the run at the same spacing
    and CFL at the defaults; ``with_`` / ``without`` name the default and the value in the text."""
    out = []
    for r in results:
        if getattr(r.config, knob) != value or r.case not in PRICED:
            continue
        base = [b for b in results if b.case == r.case and b.config.solver == r.config.solver
                and b.config.spacing == r.config.spacing and b.config.cfl == r.config.cfl and _at_defaults(b.config)]
        if base:
            b = base[0]
            key, what = PRICED[r.case]
            mean = "density_error_mean"
            compression = (f" (mean density error {100 * b.errors[mean]:.3g} against {100 * r.errors[mean]:.3g} %)"
                           if r.case == "hydrostatic" else "")
            where = f"spacing {r.config.spacing:g} m" if r.config.spacing is not None else "the scene's spacing"
            out.append(f"{r.config.solver.upper()} {what} {b.errors[key]:.3g} {with_} against {r.errors[key]:.3g} "
                       f"{without}{compression}, at {b.wall_per_sim_s:.3g} against {r.wall_per_sim_s:.3g} s/s and "
                       f"{b.steps} against {r.steps} steps ({where})")
    return out


def _cfl_prices(results) -> list[str]:
    """For each case and solver whose runs differ in the time-step factor only, the primary error and the
    cost at each factor, smallest factor first."""
    groups: dict[tuple, list] = {}
    for r in results:
        if r.case in PRICED and r.config.cfl is not None:
            knobs = tuple(getattr(r.config, knob) for knob in KNOBS)
            groups.setdefault((r.case, r.config.solver, r.config.spacing, knobs), []).append(r)
    out = []
    for (case, solver, spacing, knobs), rs in groups.items():
        if len({r.config.cfl for r in rs}) < 2:
            continue
        rs = sorted(rs, key=lambda r: r.config.cfl)
        key, what = PRICED[case]
        label = "".join(f" {k}={v}" for k, v in zip(KNOBS, knobs) if v is not None)
        where = f"spacing {spacing:g} m" if spacing is not None else "the scene's spacing"
        mean = "density_error_mean"
        compression = (" (mean compression " + " / ".join(f"{100 * r.errors[mean]:.3g}" for r in rs) + " %)"
                       if all(mean in r.errors for r in rs) else "")
        out.append(f"{solver.upper()}{label} {what} " + " / ".join(f"{r.errors[key]:.3g}" for r in rs)
                   + " at CFL " + " / ".join(f"{r.config.cfl:g}" for r in rs) + compression + ", "
                   + " / ".join(f"{r.wall_per_sim_s:.3g}" for r in rs) + f" s/s ({where})")
    return out


def _reading(results) -> list[str]:
    """A few sentences made from the numbers of this run."""
    out = []
    tank = [r for r in results if r.case == "hydrostatic" and r.config.solver in ("wcsph", "dfsph")]
    if tank:
        budget = sorted(r.wall_per_sim_s for r in tank)[len(tank) // 2]
        parts = []
        for solver in ("wcsph", "dfsph"):
            ok = [r for r in tank if r.config.solver == solver and r.wall_per_sim_s <= budget]
            if ok:
                best = min(ok, key=lambda r: r.errors["density_error_mean"])
                parts.append(f"{solver.upper()} reaches a mean density error of "
                             f"{100 * best.errors['density_error_mean']:.2g} % ({best.config.label()})")
        out.append(f"- Hydrostatic tank, within {budget:.3g} wall s per simulated s (the median cost of the "
                   f"sweep): " + "; ".join(parts) + ".")
        parts = []
        for solver in ("wcsph", "dfsph"):
            ok = [r for r in tank if r.config.solver == solver and r.errors["density_error_mean"] <= 0.001]
            if ok:
                cheap = min(ok, key=lambda r: r.wall_per_sim_s)
                parts.append(f"{solver.upper()} at {cheap.wall_per_sim_s:.3g} s/s ({cheap.config.label()}, "
                             f"{100 * cheap.errors['density_error_mean']:.2g} %)")
            else:
                parts.append(f"no {solver.upper()} run")
        out.append("- The cheapest run that keeps the tank's mean compression under 0.1 %: " + "; ".join(parts) + ".")
    dam = [r for r in results if r.case == "dam_break"]
    if dam:
        best = min(dam, key=lambda r: r.errors["front_rms_error"])
        cheap = min(dam, key=lambda r: r.wall_per_sim_s)
        text = (f"- Dam break: the front closest to Martin & Moyce is {best.config.label()} (RMS "
                f"{best.errors['front_rms_error']:.3g} a at {best.wall_per_sim_s:.3g} s/s); the cheapest run "
                f"({cheap.config.label()}, {cheap.wall_per_sim_s:.3g} s/s) is off by "
                f"{cheap.errors['front_rms_error']:.3g} a.")
        for solver in ("wcsph", "dfsph"):
            series = _series(results, "dam_break", solver)
            changes = front_changes(series)
            if len(changes) >= 2:
                model = convergence_order([r.config.spacing for r in series],
                                          [r.errors["front_rms_error"] for r in series])
                numeric = convergence_order([c[0] for c in changes], [c[1] for c in changes])
                shrinks = lambda order: "shrinks" if order > 0 else "does not shrink"  # noqa: E731
                text += (f" {solver.upper()}: the deviation from the experiment {shrinks(model)} with spacing "
                         f"(order {model:.2g}); the change between refinements {shrinks(numeric)} "
                         f"(order {numeric:.2g}).")
        out.append(text)
    steps = _cfl_prices(results)
    if steps:
        out.append("- The time-step factor (`time.cfl`, default 0.4; `time.dt_max` scaled with it, so it sets "
                   "DFSPH's step too): " + "; ".join(steps) + ".")
    gap = _knob_prices(results, "wall_gap", 0.0, "with the gap", "without")
    if gap:
        out.append("- The no-tunnelling guard's gap (`fluid.wall_gap`, default 0.5 spacing; 0 stops a particle on "
                   "the wall surface): " + "; ".join(gap) + ".")
    sweeps = _knob_prices(results, "sweep", "gauss_seidel", "by the default (auto)", "with Gauss-Seidel sweeps")
    if sweeps:
        out.append("- The constant-density solve's iteration (`dfsph.sweep`, default auto: Jacobi iterations as "
                   "SPlisHSPlasH's until a solve needs more than its least, Gauss-Seidel sweeps from then on; "
                   "gauss_seidel throughout): " + "; ".join(sweeps) + ".")
    rows = [line for entries in PAIR_ROWS
            for line in _knob_prices(results, "pair_rows", entries, "with 16-bit rows", f"with {entries} rows")]
    if rows:
        out.append("- What DFSPH's 16-bit pair rows cost (`dfsph.pair_rows`, default fixed16: V_j grad W_ij in "
                   "16-bit fixed point; float32 and float64 hold it as it is): " + "; ".join(rows) + ".")
    speeds = _knob_prices(results, "step_speed", "closing", "with the particle speed", "with closing speeds")
    if speeds:
        out.append("- The speed the CFL condition takes (`time.step_speed`, default particle: the fastest particle "
                   "with a neighbour; closing: the fastest pair closing in): " + "; ".join(speeds) + ".")
    jet = [r for r in results if r.case == "jet"]
    if jet:
        rs = sorted(jet, key=lambda r: r.config.cfl or 0)
        out.append("- Ballistic jet (no pressure): apex error " + ", ".join(
            f"{100 * r.errors['apex_error']:.2g} % at CFL {r.config.cfl:g} ({r.wall_per_sim_s:.2g} s/s)" for r in rs)
            + " of the rise v^2/2g.")
    fountain = [r for r in results if r.case == "fountain"]
    if fountain:
        worst = max(r.errors["mass_balance_error"] for r in fountain)
        text = f"- Fountain: initial + emitted - recycled = alive held with a largest imbalance of {worst:g} " \
               f"particles over every step of {len(fountain)} runs."
        for r in fountain:
            if math.isfinite(r.errors.get("apex_error", math.nan)):
                heights = ", ".join(f"{r.errors[k]:.2f} m" for k in r.errors if k.startswith("apex_")
                                    and k != "apex_error")
                refs = ", ".join(f"{h:.2f} m" for h in r.extra["apex_reference"])
                text += f" Storey apexes ({r.config.label()}): median {heights} against ballistic {refs}."
                break
        out.append(text)
    return out


def markdown(results, command: str, seconds: float) -> str:
    when = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    lines = [f"Produced by `{command}` on {when}: {len(results)} runs in {seconds:.0f} s on {cpu_text()} "
             "(a machine shared with other work, so costs carry some noise). Cost is wall seconds per "
             "simulated second of the stepping alone.", "",
             "![error against cost per case](docs/images/accuracy.png)", "",
             "**Reading** (how each error is measured, and why the dam-break front does not converge to the "
             "experiment: [docs/accuracy.md](docs/accuracy.md)).", ""]
    lines += _reading(results)
    orders = _orders(results)
    if orders:
        lines += ["", "**Convergence with resolution** (error ~ spacing^order, least squares over the spacing "
                  "series at CFL 0.4):", "", "| case | error | solver | order | errors |",
                  "| --- | --- | --- | --- | --- |"] + orders
    keys = SETTING_COLUMNS + tuple(TABLE_COLUMNS)
    heads = [k.replace("_", " ") for k in SETTING_COLUMNS] + list(TABLE_COLUMNS.values())
    lines += ["", "<details><summary>Every run</summary>", "", "| " + " | ".join(heads) + " |",
              "| " + " | ".join(["---"] * len(heads)) + " |"]
    for r in results:
        row = r.row()
        lines.append("| " + " | ".join(_fmt(row.get(k)) for k in keys) + " |")
    lines += ["", "</details>"]
    return "\n".join(lines) + "\n"


def update_readme(readme: Path, body: str) -> None:
    rewrite_section(readme, "accuracy", lambda _old: body)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="fountain_bench accuracy", description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a small sweep (under a minute)")
    p.add_argument("--out", default="accuracy_report", help="folder for accuracy.csv, accuracy.md, accuracy.png")
    p.add_argument("--readme", action="store_true",
                   help="also write the section into README.md and the plot into docs/images/accuracy.png")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = p.parse_args(argv)
    out = Path(args.out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        print(f"fountain_bench accuracy: --out {out}: {e}", file=sys.stderr)
        return 2
    runs = sweep(args.quick)
    t0 = time.perf_counter()
    results = run_sweep(runs, progress=not args.no_progress)
    seconds = time.perf_counter() - t0
    command = "fountain_bench accuracy" + (" --quick" if args.quick else "") + (" --readme" if args.readme else "")
    write_csv(results, out / "accuracy.csv")
    write_plot(results, out / "accuracy.png")
    body = markdown(results, command, seconds)
    (out / "accuracy.md").write_text(body)
    if args.readme:
        images = REPO / "docs" / "images"
        images.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(out / "accuracy.png", images / "accuracy.png")
        update_readme(REPO / "README.md", body)
    print(body)
    print(f"wrote {out / 'accuracy.csv'}, {out / 'accuracy.md'}, {out / 'accuracy.png'}"
          + (" and README.md, docs/images/accuracy.png" if args.readme else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
