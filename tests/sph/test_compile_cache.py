"""Hot loops are compiled once: a second start of the engine loads every kernel from numba's cache."""
import json
import os
import subprocess
import sys
from pathlib import Path

PROBE = r"""
import json, sys
from numba.core.registry import CPUDispatcher
from fountain_sim.sph import Scene, Simulation
import fountain_sim.sph as sph
for name in ("jet", "hydrostatic_tank", "fountain"):
    sim = Simulation(Scene.load(name).with_overrides({"fluid.spacing": 0.05} if name != "jet" else {}))
    for _ in range(3):
        sim.step()
misses = {}
for modname, mod in list(sys.modules.items()):
    if not modname.startswith("fountain_sim.sph"):
        continue
    for attr, obj in vars(mod).items():
        if isinstance(obj, CPUDispatcher) and obj.signatures:
            misses[f"{modname}.{attr}"] = sum(obj.stats.cache_misses.values())
print(json.dumps(misses))
"""


def run_probe() -> dict:
    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, PYTHONPATH=str(root) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, check=True,
                         timeout=600, cwd=root)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_second_start_compiles_nothing():
    run_probe()  # fills the cache if this checkout has never run the engine
    misses = run_probe()
    assert len(misses) >= 10, "the probe saw the engine's kernels"
    assert {k: v for k, v in misses.items() if v} == {}
