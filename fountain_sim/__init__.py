"""fountain_sim: a 3D SPH water fountain (``fountain_sim.sph``, no ROS) served as ROS 2 nodes
(``fountain_sim.ros``) and shown in Rerun."""
import ctypes
import os
import sys
from pathlib import Path

# Idle OpenMP threads sleep instead of spinning. On a machine shared with other busy processes,
# spinning workers of a parallel loop steal the cores the other workers wait for: measured on the
# 2-core development machine under load, a fountain step took 157 ms with the default policy and
# 4.6 ms with PASSIVE. libgomp reads this when numba first starts its thread pool, so it is set here,
# before any fountain_sim module can start one. A user's own setting wins. It matters only where
# numba falls back to its OpenMP layer (below).
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _preload_tbb() -> None:
    """Load the ``tbb`` wheel's libtbb.so.12 (it installs into <venv>/lib) so that numba's TBB threading
    layer, which numba tries first, loads without LD_LIBRARY_PATH naming that folder.

    Why TBB: a step runs 20-50 parallel loops, and OpenMP's sleeping workers take about 60-80 us to wake
    for each; TBB's second worker joins a loop some 7-12 us late (``fountain_bench loops``). Measured
    2026-12-14 (docs/speed.md): the 9,663-particle DFSPH fountain at 2 threads 11.4 -> 8.6 ms per step,
    and 2 threads pay from about 500 particles on (the smallest fountain, 1,840 particles: 2.3 -> 2.0
    ms), where OpenMP's needed 8,000-20,000 (the one-thread fallback of ``Simulation.step``). With a
    busy process beside it, TBB's 2 threads ran no slower than one thread. Without the library numba
    uses OpenMP, as before."""
    lib = Path(sys.prefix) / "lib" / "libtbb.so.12"
    if lib.exists():
        try:
            ctypes.CDLL(str(lib), mode=ctypes.RTLD_GLOBAL)
        except OSError:
            pass


_preload_tbb()
