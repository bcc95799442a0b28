"""Pressure solvers: one ``PressureSolver`` subclass per scheme, selected by the scene's ``solver:``."""
from .base import NoPressure, PressureSolver
from .dfsph import DFSPH
from .wcsph import WCSPH

#: scene value of ``solver`` -> class
SOLVERS: dict[str, type[PressureSolver]] = {"wcsph": WCSPH, "dfsph": DFSPH, "none": NoPressure}

__all__ = ["PressureSolver", "NoPressure", "WCSPH", "DFSPH", "SOLVERS"]
