"""Smoke tests of the speed benchmarks (peers, scaling, realtime): each runs for real at a tiny size
and prints its numbers. No timing is asserted: only that every command still runs end to end."""
from __future__ import annotations

import re
import subprocess
import sys

import pytest

from fountain_sim.bench import peers

NUMBER = r"[0-9][0-9.e+]*"


def bench(*args: str, timeout: float = 300.0) -> str:
    out = subprocess.run([sys.executable, "-c", "import sys; from fountain_sim.bench import main; "
                          "sys.exit(main(sys.argv[1:]))", *args], capture_output=True, text=True,
                         timeout=timeout, cwd=str(peers.ROOT))
    assert out.returncode == 0, out.stdout + out.stderr
    return out.stdout


def test_peers_quick_runs_both_solvers_on_both_sides():
    text = bench("peers", "--quick", "--threads", "1")
    assert "load average" in text
    for solver in ("dfsph", "wcsph"):
        assert re.search(rf"^\| ours {solver} \| 1000 \| {NUMBER} \|", text, re.M), text
        if peers.peer_python().exists():  # the optional SPlisHSPlasH venv: same case, same particles
            assert re.search(rf"^\| SPlisHSPlasH {solver} \| 1000 \| {NUMBER} \|", text, re.M), text
            assert re.search(rf"^{solver}: wall per simulated second ours/theirs = {NUMBER}", text, re.M), text
    if not peers.peer_python().exists():
        assert "SPlisHSPlasH: not installed" in text


def test_peers_rounds_alternate_the_sides_and_report_the_median():
    text = bench("peers", "--quick", "--threads", "1", "--solvers", "dfsph", "--rounds", "2")
    assert re.search(rf"^\| ours dfsph \(1/2\) \| 1000 \| {NUMBER} \|", text, re.M), text
    assert re.search(rf"^\| ours dfsph \(2/2\) \| 1000 \| {NUMBER} \|", text, re.M), text
    if peers.peer_python().exists():
        assert re.search(rf"^dfsph over 2 of 2 rounds: wall per simulated second ours/theirs {NUMBER} / {NUMBER} "
                         rf"\(median {NUMBER}\)", text, re.M), text
    # the summary itself, where a round had no peer run
    ours = {"wall_per_sim_s": 2.0, "particle_steps_per_s": 4.0, "ms_per_step": 1.0}
    line = peers.round_summary("dfsph", [peers.ratio_values(ours, {k: 2 * v for k, v in ours.items()}),
                                         peers.ratio_values(ours, {"error": "no run"}),
                                         peers.ratio_values(ours, {k: 4 * v for k, v in ours.items()})])
    assert line.startswith("dfsph over 2 of 3 rounds: wall per simulated second ours/theirs 0.50 / 0.25 "
                           "(median 0.38)"), line


def test_peer_scene_is_our_case_turned_y_up():
    scene = peers.case_scene("dfsph", n_side=10)
    config = peers.splash_scene(scene, "dfsph", 0.02)
    block = config["FluidBlocks"][0]
    r = config["Configuration"]["particleRadius"]
    assert r == 0.5 * scene.values["fluid.spacing"]
    # SPlisHSPlasH puts (end - start) / 2r - 1 particles per edge: 10 on each axis
    edges = [round((e - s) / (2 * r)) - 1 for s, e in zip(block["start"], block["end"])]
    assert edges == [10, 10, 10]
    assert config["Configuration"]["gravitation"] == [0.0, -9.81, -0.0]
    assert config["Configuration"]["DFSPH"]["maxError"] == 0.05  # percent (its packaged value), as ours
    assert scene.values["dfsph.density_tolerance"] == 0.0005
    assert scene.values["dfsph.sweep"] == "gauss_seidel"


def test_scaling_quick_prints_exponent_and_memory():
    text = bench("scaling", "--quick", "--threads", "1", "--rounds", "2")
    for size in (1000, 2744):
        assert len(re.findall(rf"^  round [12]/2: {size} fluid particles {NUMBER} ms/step$", text, re.M)) == 2, text
    assert re.search(rf"fitted exponent: ms/step ~ N\^-?{NUMBER}", text), text
    assert re.search(rf"peak RSS at {NUMBER} particles: {NUMBER} MiB", text), text
    assert re.search(r"memory: fountain .*\(growth [+-]", text), text


def test_loops_times_one_parallel_loop_at_one_and_two_threads():
    text = bench("loops", "--calls", "50", "--rounds", "1")
    assert re.search(r"numba threading layer (tbb|omp|workqueue)", text), text
    rows = re.findall(rf"^\s+(\d+)\s+({NUMBER})\s+({NUMBER})\s+({NUMBER})\s+(-?{NUMBER})\s+({NUMBER})$", text,
                      re.M)
    assert [int(r[0]) for r in rows] == [0, 5, 20, 80], text
    for _, one, two, speedup, overhead, _serial in rows:
        assert float(speedup) == pytest.approx(float(one) / float(two), rel=0.02, abs=0.01)
        assert float(overhead) == pytest.approx(float(two) - float(one) / 2, abs=0.02)
    assert float(rows[-1][1]) > float(rows[0][1])  # more square roots per element take longer
    assert float(rows[-1][5]) > float(rows[0][5])  # and serially too


def test_scaling_takes_each_size_median_over_its_rounds():
    from fountain_sim.bench.scaling import over_rounds

    def run(ms, fastest, peak, grid):
        return {"fluid": 1000, "boundary": 10, "ms_per_step": ms, "ms_min": fastest, "peak_rss_mb": peak,
                "iterations": 1.0, "stage_ms": {"grid": grid}, "rss_warm_mb": 1.0, "rss_end_mb": 1.0}

    row = over_rounds([run(5.8, 3.1, 300, 0.5), run(3.3, 3.0, 310, 0.2), run(4.9, 2.9, 305, 0.4)])
    assert row["ms_per_step"] == pytest.approx(4.9) and row["rounds_ms"] == [5.8, 3.3, 4.9]
    assert row["ms_min"] == 2.9 and row["peak_rss_mb"] == 310 and row["stage_ms"]["grid"] == pytest.approx(0.4)


def test_realtime_quick_runs_node_and_bridge():
    text = bench("realtime", "--quick", "--threads", "1", "--rounds", "2", timeout=400.0)
    assert re.search(rf"start-up, launch to first cloud: {NUMBER} s", text), text
    found = re.search(rf"^\s+3000\s+{NUMBER}\s+{NUMBER}\s+({NUMBER})\s+{NUMBER}\s+{NUMBER}\s+({NUMBER})\s+(yes|no)"
                      rf"  \(rounds ({NUMBER}) / ({NUMBER})\)$", text, re.M)
    assert found and 0 < float(found.group(2)) <= 310, text  # emitted per simulated second (rate 300)
    # the row is the slower round's (the lower middle of two)
    assert float(found.group(1)) == min(float(found.group(4)), float(found.group(5))), text


def test_realtime_engine_after_each_round_stands_beside_the_round():
    """``--engine-after``: each round's factor, then the engine alone on the same fountain after it (the
    machine's speed in that minute); the row still the median round's."""
    text = bench("realtime", "--quick", "--threads", "1", "--rounds", "2", "--solver", "dfsph", "--cfl", "0.8",
                 "--engine-after", timeout=400.0)
    found = re.search(rf"^\s+3000\s+{NUMBER}\s+{NUMBER}\s+({NUMBER})\s+{NUMBER}\s+{NUMBER}\s+{NUMBER}\s+(yes|no)"
                      rf"  \(rounds ({NUMBER}) / ({NUMBER}); engine alone after each ({NUMBER}) / ({NUMBER})\)$",
                      text, re.M)
    assert found, text
    assert float(found.group(1)) == min(float(found.group(3)), float(found.group(4))), text
    assert float(found.group(5)) > 0 and float(found.group(6)) > 0, text


def test_realtime_engine_after_is_refused_with_engine(capsys):
    from fountain_sim.bench import realtime

    with pytest.raises(SystemExit) as stop:
        realtime.main(["--engine", "--engine-after"])
    assert stop.value.code == 2
    assert "--engine-after goes with the node's rounds, not with --engine" in capsys.readouterr().err


def test_realtime_judges_a_count_by_its_median_round():
    from fountain_sim.bench.realtime import median_run

    runs = [{"factor": f, "holds": f >= 0.98, "cloud_hz": 30.0} for f in (1.01, 0.91, 0.99)]
    row = median_run(runs)
    assert row["factor"] == 0.99 and row["holds"] and row["round_factors"] == [1.01, 0.91, 0.99]
    assert median_run(runs[:2])["factor"] == 0.91  # of two, the lower


def test_realtime_engine_times_the_engine_alone():
    # --cfl 0.8: the fountain's DFSPH step is CFL-bound (7 m/s jet), 0.8 x 0.025 m / 7 m/s = 2.9 ms; above the
    # scene's dt_max of 2 ms only if --cfl scaled dt_max too
    text = bench("realtime", "--engine", "--quick", "--solver", "dfsph", "--threads", "1", "--cfl", "0.8",
                 timeout=400.0)
    found = re.search(rf"^\s+3000: ({NUMBER}) particles \(({NUMBER}) emitted, ({NUMBER}) without a neighbour\), "
                      rf"{NUMBER} ms/step, dt ({NUMBER}) ms, {NUMBER} x real time; stages ms: .*pressure {NUMBER}",
                      text, re.M)
    assert found, text
    alive, emitted, isolated, dt = (float(found.group(k)) for k in (1, 2, 3, 4))
    assert 2.2 < dt < 3.2, text
    assert 0 < emitted < alive and isolated <= emitted, text
    assert "fountain (dfsph, cfl 0.8), engine alone" in text, text
    rate = re.search(rf"^\s+emitted ({NUMBER}) per simulated s \(the scene's rate 300\)$", text, re.M)
    assert rate and 0 < float(rate.group(1)) <= 310, text
    limits = re.search(rf"the fastest particle with a neighbour ({NUMBER}) m/s \(emitted in the last two steps in "
                       rf"({NUMBER}) % of them\); the fastest neighbour pair or wall contact ({NUMBER}) m/s apart, so a "
                       rf"CFL rule on relative speeds would allow ({NUMBER}) ms; the fastest closing in at ({NUMBER}) m/s, "
                       rf"({NUMBER}) ms; real time needs <= ({NUMBER}) ms", text)
    assert limits, text
    speed, fresh, relative, relative_dt, close, close_dt, needs = (float(limits.group(k)) for k in range(1, 8))
    assert 6.0 < speed < 8.0 and 0 <= fresh <= 100, text  # the 7 m/s storey sets the step
    assert relative_dt == pytest.approx(min(4.0, 0.8 * 25.0 / relative), rel=2e-3) and needs == dt, text
    assert 0 < close <= relative and close_dt == pytest.approx(min(4.0, 0.8 * 25.0 / close), rel=2e-3), text


def test_realtime_engine_without_the_emitter_keeps_the_basin_water():
    text = bench("realtime", "--engine", "--quick", "--no-emitter", "--solver", "dfsph", "--threads", "1",
                 timeout=400.0)
    found = re.search(rf"^\s+3000: ({NUMBER}) particles \(0 emitted, 0 without a neighbour\)", text, re.M)
    assert found and float(found.group(1)) > 0, text
    assert "fountain (dfsph, emitter off), engine alone" in text, text


def test_realtime_fountain_scene_follows_the_count_and_cfl():
    from fountain_sim.bench.realtime import fountain_with
    from fountain_sim.sph import Scene, Simulation

    base = Scene.load("fountain").values
    path, initial = fountain_with(3000, "dfsph", cfl=0.8)
    scene = Scene.load(str(path))
    assert scene.solver == "dfsph"
    assert scene.values["time.cfl"] == 0.8
    assert scene.values["time.dt_max"] == pytest.approx(2.0 * base["time.dt_max"])
    assert Simulation(scene).initial_count == initial
    assert 1000 < initial < 3000  # the basin water; the steady spray (300/s x 4 s) makes up the rest
    plain = Scene.load(str(fountain_with(3000, "dfsph")[0])).values
    assert plain["time.cfl"] == base["time.cfl"] and plain["time.dt_max"] == base["time.dt_max"]
    assert plain["time.step_speed"] == base["time.step_speed"] == "particle"
    closing = Scene.load(str(fountain_with(3000, "dfsph", step_speed="closing")[0])).values
    assert closing["time.step_speed"] == "closing" and closing["time.cfl"] == base["time.cfl"]


def test_readme_blocks_of_other_commands_stay(tmp_path):
    readme = tmp_path / "README.md"
    readme.write_text("# x\n<!-- speed:begin (generated) -->\n*Not yet generated.*\n<!-- speed:end -->\ntail\n")
    peers.update_readme("peers", ["first"], readme)
    peers.update_readme("scaling", ["growth"], readme)
    peers.update_readme("peers", ["second"], readme)
    text = readme.read_text()
    assert "first" not in text and "Not yet generated" not in text
    assert text.index("<!-- peers -->\nsecond\n<!-- /peers -->") < text.index("<!-- scaling -->\ngrowth\n")
    assert text.endswith("<!-- speed:end -->\ntail\n")


def test_realtime_bisects_between_the_last_count_that_held_and_the_first_that_did_not():
    from fountain_sim.bench.realtime import bisect_counts

    tried = []

    def holds(count):  # a machine that holds up to 2,140 particles
        tried.append(count)
        return count <= 2140

    assert bisect_counts(holds, 1500, 2500, 2) == 2000
    assert tried == [2000, 2250]
    tried.clear()
    assert bisect_counts(holds, 1500, 2500, 4) == 2125 and tried == [2000, 2250, 2125, 2187]
    assert bisect_counts(lambda c: None, 1500, 2500, 3) == 1500  # a run that failed stops the search
    assert bisect_counts(holds, 1500, 1501, 3) == 1500           # nothing left between them


@pytest.mark.parametrize("command", ["peers", "scaling", "realtime"])
@pytest.mark.parametrize("option, value", [("--rounds", "0"), ("--threads", "two")])
def test_a_count_below_one_is_refused_with_its_name_and_what_is_allowed(command, option, value, capsys):
    import importlib

    module = importlib.import_module(f"fountain_sim.bench.{command}")
    with pytest.raises(SystemExit) as stop:
        module.main([option, value])
    assert stop.value.code == 2
    assert f"argument {option}: {value!r} is not allowed: a whole number of at least 1" in capsys.readouterr().err
