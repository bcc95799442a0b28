"""The SPH engine: plain numerics (numpy + numba), no ROS.

    from fountain_sim.sph import Scene, Simulation
    sim = Simulation(Scene.load("fountain"), seed=0)
    sim.advance(0.5)
    sim.state["position"], sim.stats()

See docs/engine.md.
"""
import os

# Idle OpenMP threads sleep instead of spinning. On a machine shared with other busy processes,
# spinning workers of a parallel loop steal the cores the other workers wait for: measured on the
# 2-core development machine under load, a fountain step took 157 ms with the default policy and
# 4.6 ms with PASSIVE (libgomp reads this when numba first starts its thread pool). A user's own
# setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from ..settings import SettingError  # noqa: E402
from .scene import Scene, SceneError  # noqa: E402
from .simulation import Simulation  # noqa: E402

__all__ = ["Scene", "SceneError", "Simulation", "SettingError"]
