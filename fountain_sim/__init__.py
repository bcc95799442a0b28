"""fountain_sim: a 3D SPH water fountain (``fountain_sim.sph``, no ROS) served as ROS 2 nodes
(``fountain_sim.ros``) and shown in Rerun."""
import os

# Idle OpenMP threads sleep instead of spinning. On a machine shared with other busy processes,
# spinning workers of a parallel loop steal the cores the other workers wait for: measured on the
# 2-core development machine under load, a fountain step took 157 ms with the default policy and
# 4.6 ms with PASSIVE. libgomp reads this when numba first starts its thread pool, so it is set here,
# before any fountain_sim module can start one. A user's own setting wins.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
