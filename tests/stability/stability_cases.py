"""Shared pieces of the stability suite: coarse scenes built from the built-in ones, the solvers to run
them with, and a loop that checks the invariants after every step."""
from __future__ import annotations

import numpy as np

from fountain_sim.sph import Scene, Simulation
from fountain_sim.sph.invariants import Invariants
from fountain_sim.sph.solvers import SOLVERS

#: pressure solvers the hard cases run with: every registered one (DFSPH once it exists)
PRESSURE_SOLVERS = [name for name in SOLVERS if name != "none"]


def make(scene: str | Scene, solver: str = "wcsph", seed: int = 0, **overrides) -> Simulation:
    """A simulation of a built-in scene (or a Scene) run with ``solver``, with dotted-key overrides.
    Switching solver drops the old solver's own settings (a DFSPH scene has no ``fluid.stiffness``)."""
    base = Scene.load(scene) if isinstance(scene, str) else scene
    if solver != base.solver:
        data = base.to_dict()
        kept = {s.key for s in SOLVERS[solver].SETTINGS}
        for setting in SOLVERS[base.solver].SETTINGS:
            section, _, sub = setting.key.partition(".")
            if setting.key not in kept and isinstance(data.get(section), dict):
                data[section].pop(sub, None)
        data["solver"] = solver
        base = Scene.from_dict(data, source=base.name)
    return Simulation(base.with_overrides(overrides) if overrides else base, seed=seed)


def run(sim: Simulation, seconds: float, inv: Invariants | None, max_steps: int = 200_000) -> int:
    """Step ``sim`` for ``seconds`` of simulated time, checking ``inv`` after every step; returns steps."""
    end = sim.time + seconds
    steps = 0
    while sim.time < end - 1e-12:
        dt = sim.step()
        assert dt > 0.0, f"the simulation paused: {sim.stats()['paused_reason']}"
        steps += 1
        assert steps <= max_steps, f"{steps} steps for {seconds} s: the time step collapsed (dt={dt:.3g} s)"
        if inv is not None:
            inv.check()
    return steps


def rows_by_id(sim: Simulation) -> np.ndarray:
    """Row order that sorts the alive particles by id (rows move every step, ids do not)."""
    return np.argsort(sim.state.id, kind="stable")
