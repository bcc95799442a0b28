"""The accuracy-cost feature: DFSPH against its tolerance, errors that fall with resolution, and the
``fountain_bench accuracy --quick`` report as a real process."""
from __future__ import annotations

import csv
import re
import subprocess
import sys

import numpy as np
import pytest

from fountain_sim.sph import Scene, SceneError, Simulation
from fountain_sim.validation import (DAM_A, RunConfig, ballistic_apex, convergence_order, front_rms_error,
                                     martin_moyce, pressure_profile_error, run, scene_for)

BENCH = [sys.executable, "-c", "import sys; from fountain_sim.bench import main; sys.exit(main(sys.argv[1:]))",
         "accuracy"]


def test_dfsph_holds_its_tolerance_where_wcsph_at_the_same_step_cannot():
    """Same tank, same step (2 ms): DFSPH iterates until the mean compression is under its 0.1 %
    tolerance; WCSPH with the stiffness whose CFL step is 2 ms compresses by several times that."""
    spacing, dt = 0.05, 0.002
    dfsph = run("hydrostatic", RunConfig("dfsph", spacing=spacing))
    stiffness = 1000.0 * (0.4 * spacing / dt) ** 2 / 7.0  # Tait: c = sqrt(7 B / rho0) = cfl spacing / dt
    wcsph = run("hydrostatic", RunConfig("wcsph", spacing=spacing, stiffness=stiffness))
    values = scene_for("hydrostatic", RunConfig("dfsph", spacing=spacing)).values
    tolerance = values["dfsph.density_tolerance"]
    least = values["dfsph.min_iterations"] + values["dfsph.min_divergence_iterations"]
    # the same step: DFSPH at dt_max throughout; WCSPH within 5 % of it (its CFL adds the flow speed to c)
    assert dfsph.steps == round(0.5 / dt) and abs(wcsph.steps - dfsph.steps) <= 0.05 * dfsph.steps, \
        (dfsph.steps, wcsph.steps)
    assert dfsph.errors["density_error_mean"] <= tolerance, dfsph.errors
    assert wcsph.errors["density_error_mean"] > 3 * tolerance, wcsph.errors
    assert least >= 3 and dfsph.solver_iterations >= least * dfsph.steps  # both solves, each at least its least
    assert wcsph.solver_iterations == wcsph.steps


def test_dfsph_runs_at_least_its_least_iterations_per_solve():
    """The least iterations are settings: every step's solves run at least that many, and more least
    iterations buy a lower compression at rest (the tolerance alone stops the solve sooner)."""
    base = scene_for("hydrostatic", RunConfig("dfsph", spacing=0.06))
    means = []
    for least, least_v in ((0, 0), (4, 3)):
        sim = Simulation(base.with_overrides({"dfsph.min_iterations": least,
                                              "dfsph.min_divergence_iterations": least_v}))
        for _ in range(20):
            sim.step()
            assert sim.solver.iterations >= least and sim.solver.divergence_iterations >= least_v
        means.append(sim.stats()["density_error_mean"])
    assert means[1] < means[0], means


def test_dfsph_fills_stats_like_wcsph():
    sim = Simulation(scene_for("hydrostatic", RunConfig("dfsph", spacing=0.06)))
    sim.advance(0.02)
    s = sim.stats()
    assert s["solver"] == "dfsph" and s["solver_iterations"] >= 2
    rho = sim.state.density / 1000.0
    assert s["density_error_mean"] == pytest.approx(np.maximum(rho - 1, 0).mean())
    assert 0 <= s["density_error_mean"] <= s["density_error_max"] < 0.01
    assert np.all(np.isfinite(sim.state.pressure)) and sim.state.pressure.max() > 0


def test_dfsph_scene_rejects_wcsph_settings_by_name():
    text = "name: t\nsolver: dfsph\nfluid: {stiffness: 1000.0}\n"
    with pytest.raises(SceneError) as e:
        Scene.from_yaml(text)
    assert e.value.key == "fluid.stiffness" and "wcsph" in str(e.value)
    with pytest.raises(SceneError) as e:
        Scene.from_yaml("name: t\nsolver: dfsph\ndfsph: {density_tolerance: -1}\n")
    assert e.value.key == "dfsph.density_tolerance"


@pytest.mark.parametrize("solver", ["wcsph", "dfsph"])
def test_hydrostatic_pressure_error_falls_with_spacing(solver):
    """At 0.0375 and at 0.025 m below the 0.06 m tank's error: at rest DFSPH's pressure is what its solves,
    stopping on a mean error, leave over many steps, and a change can let it drift at one spacing only
    (one least divergence iteration: 0.25 at 0.025 m, against 0.06 with two)."""
    coarse = run("hydrostatic", RunConfig(solver, spacing=0.06, cfl=0.4))
    for spacing in (0.0375, 0.025):
        fine = run("hydrostatic", RunConfig(solver, spacing=spacing, cfl=0.4))
        assert fine.errors["pressure_profile_error"] < 0.9 * coarse.errors["pressure_profile_error"], \
            (spacing, coarse.errors, fine.errors)


def test_dfsph_pressure_profile_holds_at_a_long_step():
    """The tank at CFL 0.8 (dt_max 4 ms, steps of about 3 ms) reads the pressure profile it reads at CFL
    0.4 (2 ms steps). The case advances to each of its samples: until advance() spread the time left
    evenly, the step landing on a sample was the short remainder, and DFSPH's pressure, the impulse of a
    projection over the step, read 0.51 rho0 g H of error there against 0.10 at CFL 0.4."""
    short = run("hydrostatic", RunConfig("dfsph", spacing=0.06, cfl=0.4))
    long = run("hydrostatic", RunConfig("dfsph", spacing=0.06, cfl=0.8))
    assert long.steps < 0.6 * short.steps, (long.steps, short.steps)
    assert long.errors["pressure_profile_error"] < 1.3 * short.errors["pressure_profile_error"], \
        (short.errors, long.errors)


def test_dam_break_front_error_falls_with_spacing():
    """The numerical error of the front falls as the spacing shrinks: successive refinements a/5 -> a/10
    -> a/15 move the front Z(T) less and less (Cauchy convergence, on the Martin & Moyce instants).
    Against the experiment itself the error does not fall: the converged free-slip, inviscid front runs
    about 0.3 a ahead of Martin & Moyce's (docs/accuracy.md); the test pins that it stays within 0.4 a.
    The convergence is slow and the splash chaotic: the second change is 0.78 (1 thread) to 0.87 (2 threads,
    another summation order) of the first, so the bound is 0.95."""
    data = martin_moyce()
    fronts = []
    for k in (5, 10, 15):
        r = run("dam_break", RunConfig("dfsph", spacing=DAM_A / k, cfl=0.4))
        T = np.asarray(r.extra["times"]) * np.sqrt(2 * 9.81 / DAM_A)
        inside = data[data[:, 0] <= T[-1], 0]
        assert inside.size >= 4
        fronts.append(np.interp(inside, T, np.asarray(r.extra["fronts"]) / DAM_A))
        assert r.errors["front_rms_error"] < 0.4, (k, r.errors)
    change = [float(np.sqrt(np.mean((b - a) ** 2))) for a, b in zip(fronts, fronts[1:])]
    assert change[1] < 0.95 * change[0], change


def test_reference_answers_and_measures():
    data = martin_moyce()
    assert data.shape[1] == 2 and np.all(np.diff(data[:, 0]) > 0) and data[0, 1] > 1.0
    # a front that follows the data exactly has zero error; one a/10 ahead has 0.1
    a, g = 0.25, 9.81
    t = data[:, 0] / np.sqrt(2 * g / a)
    assert front_rms_error(t, data[:, 1] * a, a)[0] == pytest.approx(0.0, abs=1e-12)
    assert front_rms_error(t, data[:, 1] * a + 0.1 * a, a)[0] == pytest.approx(0.1)
    z = np.linspace(0, 0.3, 50)
    assert pressure_profile_error(z, 1000 * 9.81 * (0.3 - z), 0.3) == pytest.approx(0.0, abs=1e-12)
    assert ballistic_apex(0.1, 5.0) == pytest.approx(0.1 + 25 / (2 * 9.81))
    assert convergence_order([0.1, 0.05, 0.025], [4.0, 1.0, 0.25]) == pytest.approx(2.0)


def test_jet_apex_and_fountain_mass_balance():
    jet = run("jet", RunConfig("none", cfl=0.4))
    assert jet.extra["apex_particles"] > 50 and jet.errors["apex_error"] < 0.01
    fountain = run("fountain", RunConfig("dfsph", spacing=0.04, duration=0.2))
    assert fountain.errors["mass_balance_error"] == 0.0 and fountain.steps > 0


def test_scene_for_rejects_bad_combinations():
    with pytest.raises(ValueError, match="wcsph"):
        scene_for("hydrostatic", RunConfig("dfsph", stiffness=1000.0))
    with pytest.raises(ValueError, match="pair_rows applies to solver 'dfsph' only"):
        scene_for("hydrostatic", RunConfig("wcsph", pair_rows="float64"))
    with pytest.raises(SceneError) as e:
        scene_for("hydrostatic", RunConfig("dfsph", pair_rows="float16"))
    assert e.value.key == "dfsph.pair_rows" and "fixed16" in str(e.value)
    with pytest.raises(ValueError, match="ballistic"):
        scene_for("jet", RunConfig("wcsph"))
    with pytest.raises(SceneError) as e:
        scene_for("hydrostatic", RunConfig("wcsph", kernel="gauss"))
    assert e.value.key == "fluid.kernel"


def test_the_reading_prices_the_time_step_factor_on_runs_that_differ_in_it_only():
    """The time-step line groups runs by case, solver, spacing and every other knob, and lists error and
    cost by factor; a run that differs in another knob too is not in its group."""
    from fountain_sim.bench.accuracy import _cfl_prices
    from fountain_sim.validation import Result

    def result(cfl, error, wall, **knobs):
        return Result("hydrostatic", RunConfig("dfsph", spacing=0.03, cfl=cfl, **knobs),
                      {"pressure_profile_error": error, "density_error_mean": error / 50}, wall_s=wall,
                      simulated_s=0.5, steps=10)

    lines = _cfl_prices([result(0.8, 0.05, 0.5), result(0.4, 0.07, 1.0), result(0.4, 0.06, 1.0, sweep="gauss_seidel"),
                         result(0.2, 0.04, 2.0)])
    assert lines == ["DFSPH tank p-profile error 0.04 / 0.07 / 0.05 at CFL 0.2 / 0.4 / 0.8 (mean compression "
                     "0.08 / 0.14 / 0.1 %), 4 / 2 / 1 s/s (spacing 0.03 m)"], lines


def test_quick_report_is_well_formed(tmp_path):
    done = subprocess.run(BENCH + ["--quick", "--no-progress", "--out", str(tmp_path)], capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    with open(tmp_path / "accuracy.csv") as f:
        rows = list(csv.DictReader(f))
    assert {r["case"] for r in rows} == {"hydrostatic", "dam_break", "jet", "fountain"}
    assert {r["solver"] for r in rows} >= {"wcsph", "dfsph", "none"}
    for r in rows:
        assert float(r["wall_per_sim_s"]) > 0 and int(r["steps"]) > 0 and float(r["particle_steps_per_s"]) > 0
    for r in rows:
        if r["case"] == "hydrostatic":
            assert float(r["density_error_mean"]) >= 0 and float(r["pressure_profile_error"]) > 0
        if r["case"] == "dam_break":
            assert float(r["front_rms_error"]) > 0
    md = (tmp_path / "accuracy.md").read_text()
    assert "| case | solver | spacing |" in md and "docs/images/accuracy.png" in md
    assert md.count("\n| hydrostatic |") >= 4
    # a knob varied one at a time gets its price against the run at the defaults
    assert re.search(r"^- What DFSPH's 16-bit pair rows cost .*: DFSPH tank p-profile error [0-9.e-]+ with 16-bit rows "
                     r"against [0-9.e-]+ with float64 rows \(mean density error", md, re.M), md
    png = (tmp_path / "accuracy.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_bad_out_folder_is_a_clear_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    done = subprocess.run(BENCH + ["--quick", "--out", str(blocker / "sub")], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and "--out" in done.stderr
