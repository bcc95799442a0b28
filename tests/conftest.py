"""Test-session environment shared by every test.

- DDS discovery stays on this machine (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
- Each test session takes a ROS_DOMAIN_ID of its own: the first id in 1..100 whose lock file it can
  lock exclusively. The lock is held for the session, so two suites on one machine never share a
  domain (and never see each other's nodes), and the id is free again when the session ends.
- ``spawn`` starts real processes (nodes, launch scripts) in their own process group with that
  environment, logs to a file, and stops them at teardown (SIGINT, then SIGKILL).
- SIGINT is not ignored in this process: a suite started where it is (under ``nohup``, or as ``cmd &``
  in a script) would hand the ignored SIGINT on to every process it spawns, and the launch script
  (which cannot trap a signal ignored at its start) and ``rerun --save`` would not stop on it.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fountain_sim.ros.domain import take_domain_id

ROOT = Path(__file__).resolve().parent.parent

if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)


os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
if "FOUNTAIN_TEST_DOMAIN_ID" in os.environ:  # a parent test session handed its domain down
    os.environ["ROS_DOMAIN_ID"] = os.environ["FOUNTAIN_TEST_DOMAIN_ID"]
else:
    _DOMAIN, _DOMAIN_LOCK = take_domain_id()
    os.environ["ROS_DOMAIN_ID"] = str(_DOMAIN)
    os.environ["FOUNTAIN_TEST_DOMAIN_ID"] = str(_DOMAIN)


class Process:
    """A real child process with its own process group and a log file."""

    def __init__(self, argv: list[str], log_path: Path, env: dict[str, str] | None = None, cwd: Path = ROOT):
        self.argv = argv
        self.log_path = log_path
        self._log = open(log_path, "w")
        full_env = dict(os.environ)
        full_env.update(env or {})
        full_env.setdefault("PYTHONUNBUFFERED", "1")
        self.popen = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT, env=full_env,
                                      cwd=str(cwd), start_new_session=True)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def alive(self) -> bool:
        return self.popen.poll() is None

    def log(self) -> str:
        """Everything the process wrote so far (also after ``stop``)."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def wait_for_log(self, text: str, timeout: float = 60.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log():
                return True
            if not self.alive():
                return text in self.log()
            time.sleep(0.2)
        return False

    def signal(self, sig: int) -> None:
        if self.alive():
            try:
                os.killpg(self.popen.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, timeout: float = 15.0) -> int | None:
        """SIGINT the group, wait, then SIGKILL; returns the exit code."""
        self.signal(signal.SIGINT)
        try:
            self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.signal(signal.SIGKILL)
            self.popen.wait(timeout=5)
        self._log.close()
        return self.popen.returncode


@pytest.fixture
def spawn(tmp_path):
    """Factory: ``spawn(argv, name='sim', env={...}) -> Process``; all are stopped at teardown."""
    started: list[Process] = []

    def _spawn(argv: list[str], name: str = "proc", env: dict[str, str] | None = None) -> Process:
        proc = Process(argv, tmp_path / f"{name}-{len(started)}.log", env=env)
        started.append(proc)
        return proc

    yield _spawn
    for proc in reversed(started):
        proc.stop()


@pytest.fixture(scope="session")
def python() -> str:
    return sys.executable


@pytest.fixture(scope="session")
def root() -> Path:
    """The repository root."""
    return ROOT
