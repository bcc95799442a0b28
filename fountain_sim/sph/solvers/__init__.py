"""Pressure solvers: one ``PressureSolver`` subclass per scheme, selected by the scene's ``solver:``."""
from .base import NoPressure, PressureSolver
from .wcsph import WCSPH

#: scene value of ``solver`` -> class; DFSPH registers here when it exists
SOLVERS: dict[str, type[PressureSolver]] = {"wcsph": WCSPH, "none": NoPressure}

__all__ = ["PressureSolver", "NoPressure", "WCSPH", "SOLVERS"]
