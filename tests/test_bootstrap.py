"""The bootstrap is idempotent and never mistakes a failed build for a good one."""
import os
import shutil
import subprocess
import sys
from pathlib import Path


def run_bootstrap(root: Path, **env):
    return subprocess.run([str(root / "launch_scripts/bootstrap")], capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, **env))


def test_second_run_skips_every_step(root):
    # The suite itself ran the bootstrap; a second run finds every step up to date and does nothing.
    run = run_bootstrap(root)
    assert run.returncode == 0, run.stderr
    for step in ("1/3 venv: up to date", "2/3 fountain_msgs: up to date", "3/3 fountain_sim: up to date"):
        assert step in run.stderr, run.stderr


def test_failed_step_is_named_and_not_stamped(tmp_path, root):
    # A copy of the project whose interface file is broken, using the already-built venv.
    copy = tmp_path / "project"
    for name in ("launch_scripts", "fountain_msgs"):
        shutil.copytree(root / name, copy / name)
    for name in ("setup.py", "setup.cfg", "package.xml"):
        shutil.copy(root / name, copy / name)
    (copy / "fountain_msgs/msg/SimStats.msg").write_text("uint64 step\nnot_a_type broken field\n")
    venv = str(Path(sys.prefix))

    for attempt in range(2):  # the second attempt must not take the first one's leftovers for good
        run = run_bootstrap(copy, FOUNTAIN_VENV=venv)
        assert run.returncode == 1, run.stderr
        assert "1/3 venv: up to date" in run.stderr
        assert "FAILED at step 'fountain_msgs'" in run.stderr
        assert "rerun 'launch_scripts/bootstrap'" in run.stderr
        assert not (copy / "install/.fountain_msgs-stamp").exists()
