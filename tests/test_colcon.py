"""A ROS 2 user builds both packages with colcon, as the README says, against the venv as ROS prefix,
then imports fountain_msgs (and loads its C type support) from the colcon install space alone."""
import os
import subprocess
import sys
from pathlib import Path


def test_colcon_builds_both_packages(tmp_path, root):
    venv = Path(sys.prefix)
    env = dict(os.environ, AMENT_PREFIX_PATH=str(venv))
    env.pop("PYTHONPATH", None)  # the bootstrap's own fountain_msgs install must not be what gets imported
    build = subprocess.run(
        [str(venv / "bin/colcon"), "--log-base", str(tmp_path / "log"), "build",
         "--base-paths", str(root / "fountain_msgs"), str(root),
         "--build-base", str(tmp_path / "build"), "--install-base", str(tmp_path / "install"),
         "--cmake-args", f"-DPython3_EXECUTABLE={venv / 'bin/python'}", "-DBUILD_TESTING=OFF"],
        cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    assert "2 packages finished" in build.stdout

    probe = (
        "import fountain_msgs.msg as m, fountain_msgs.srv as s, fountain_sim;"
        "m.SimStats.__class__.__import_type_support__();"
        "s.LoadScene.__class__.__import_type_support__();"
        "print(m.__file__); print(fountain_sim.__file__)")
    clean = {k: v for k, v in os.environ.items()
             if k not in ("PYTHONPATH", "LD_LIBRARY_PATH", "AMENT_PREFIX_PATH", "_ROS_WHEELS_BOOTSTRAP_COMPLETE")}
    run = subprocess.run(
        ["bash", "-c", f"source {tmp_path / 'install/setup.bash'} && exec {venv / 'bin/python'} -c '{probe}'"],
        cwd=tmp_path, env=clean, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
    msgs_file, sim_file = run.stdout.split()
    assert msgs_file.startswith(str(tmp_path / "install/fountain_msgs"))
    assert sim_file.startswith(str(tmp_path / "install/fountain_sim"))
    assert (tmp_path / "install/fountain_sim/lib/fountain_sim/fountain_sim").exists()
