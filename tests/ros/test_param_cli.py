"""fountain_param against a running fountain_sim node: the ros2 param verbs, as real processes."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml

from fountain_sim.ros import FIRST_CLOUD_LOG

BIN = Path(sys.executable).parent


def param(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "fountain_param"), *args], capture_output=True, text=True, timeout=timeout)


def test_list_get_set_describe_dump_load(spawn, tmp_path):
    sim = spawn([str(BIN / "fountain_sim"), "--ros-args", "-p", "scene:=jet"], name="fountain_sim")
    assert sim.wait_for_log(FIRST_CLOUD_LOG, timeout=300), sim.log()

    listed = param("list", "/fountain_sim")
    assert listed.returncode == 0, listed.stderr
    names = listed.stdout.split()
    assert {"emitter.rate", "emitter.speeds", "gravity", "scene", "paused"} <= set(names)
    assert param("list", "fountain_sim", "emitter.").stdout.split() == [n for n in names if n.startswith("emitter.")]

    assert param("get", "/fountain_sim", "emitter.rate").stdout == "Double value is: 400.0\n"
    done = param("set", "/fountain_sim", "emitter.rate", "300")  # an integer, as ros2 param set sends it
    assert (done.returncode, done.stdout) == (0, "Set parameter successful\n"), done.stderr
    assert param("get", "/fountain_sim", "emitter.rate", "--hide-type").stdout == "300.0\n"
    assert param("set", "/fountain_sim", "emitter.speeds", "[3, 6]").returncode == 0
    assert param("get", "/fountain_sim", "emitter.speeds").stdout == "Double values are: [3.0, 6.0]\n"

    refused = param("set", "/fountain_sim", "emitter.rate", "-1")
    assert refused.returncode == 1
    assert refused.stderr.startswith("fountain_param: Setting parameter failed: emitter.rate: -1 is out of range "
                                     "(allowed: a number in [0, 1e+06] 1/s)")
    assert param("get", "/fountain_sim", "emitter.rate").stdout == "Double value is: 300.0\n"
    unknown = param("get", "/fountain_sim", "emitter.rat")
    assert unknown.returncode == 1
    assert "parameter emitter.rat is not declared on /fountain_sim; did you mean 'emitter.rate'?" in unknown.stderr
    assert "Traceback" not in unknown.stderr

    described = param("describe", "/fountain_sim", "emitter.rate", "fluid.spacing")
    assert described.returncode == 0, described.stderr
    text = described.stdout
    assert "Parameter name: emitter.rate\n  Type: double\n  Description: emission rate" in text
    assert "    Min value: 0.0\n    Max value: 1000000.0\n" in text
    assert "Parameter name: fluid.spacing" in text and "    Read only: true" in text

    dumped = param("dump", "/fountain_sim")
    assert dumped.returncode == 0, dumped.stderr
    tree = yaml.safe_load(dumped.stdout)["/fountain_sim"]["ros__parameters"]
    assert tree["emitter"]["rate"] == 300.0 and tree["emitter"]["speeds"] == [3.0, 6.0]
    assert tree["scene"] == "jet" and tree["fluid"]["spacing"] == 0.02

    tree["emitter"]["rate"] = 123.0
    tree["gravity"] = [0, 0, -5]  # integers in a float list
    edited = tmp_path / "edited.yaml"
    edited.write_text(yaml.safe_dump({"/fountain_sim": {"ros__parameters": tree}}))
    loaded = param("load", "/fountain_sim", str(edited))  # read-only ones at their value load back too
    assert loaded.returncode == 0, loaded.stderr
    assert "Set parameter emitter.rate successful" in loaded.stdout
    assert param("get", "/fountain_sim", "emitter.rate").stdout == "Double value is: 123.0\n"
    assert param("get", "/fountain_sim", "gravity").stdout == "Double values are: [0.0, 0.0, -5.0]\n"

    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    emitter: {jitter: 0.001, angle_step: -4}\n")
    partly = param("load", "fountain_sim", str(bad))
    assert partly.returncode == 1
    assert "Set parameter emitter.jitter successful" in partly.stdout
    assert "Set parameter emitter.angle_step failed: emitter.angle_step: -4 is out of range" in partly.stderr
    assert sim.alive()


def test_a_missing_node_is_named():
    missing = param("--timeout", "1", "get", "/no_such_node", "x")
    assert missing.returncode == 1
    assert "node /no_such_node not found" in missing.stderr
    usage = param("frobnicate", "/fountain_sim")
    assert usage.returncode == 2 and "invalid choice: 'frobnicate'" in usage.stderr
