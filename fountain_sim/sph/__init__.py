"""The SPH engine: plain numerics (numpy + numba), no ROS.

    from fountain_sim.sph import Scene, Simulation
    sim = Simulation(Scene.load("fountain"), seed=0)
    sim.advance(0.5)
    sim.state.positions, sim.stats()

See docs/engine.md.
"""
from ..settings import SettingError
from .scene import Scene, SceneError
from .simulation import Simulation

__all__ = ["Scene", "SceneError", "Simulation", "SettingError"]
