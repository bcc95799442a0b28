"""The stability suite's set-up. Helpers shared by its files live in ``stability_cases.py`` (this folder
goes on sys.path: pytest runs in importlib mode, which does not put it there).

Numba runs this suite's small scenes (a few hundred particles) on one thread: on a shared 2-core machine the
second thread's start-up and contention cost more than it saves (0.4 ms vs 9 ms per step measured),
and the results do not depend on the thread count.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numba
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from stability_cases import PRESSURE_SOLVERS  # noqa: E402


@pytest.fixture(autouse=True)
def one_numba_thread():
    """One thread for this suite's tests only; the thread count is restored after each."""
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    yield
    numba.set_num_threads(before)


@pytest.fixture(params=PRESSURE_SOLVERS)
def solver(request) -> str:
    return request.param
