"""``fountain_bench``: benchmarks that print measured numbers (never used as test assertions).

Each subcommand lives in its own module ``fountain_sim.bench.<name>`` with a ``main(argv)``;
this dispatcher imports only the one asked for, so a benchmark's dependencies cost nothing
to the others.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys

COMMANDS = {
    "throughput": "engine ms/step, particle-steps/s and per-stage breakdown",
    "pipeline": "PointCloud2 encode time and cloud delivery into Rerun",
    "accuracy": "accuracy-cost sweep over solver, spacing, time step and kernel",
    "peers": "against SPlisHSPlasH on its own dam break",
    "scaling": "cost per step from 10k to 200k particles (fitted exponent), peak RSS, steady memory",
    "realtime": "largest fountain at real time with the node and bridge (--engine: the engine alone); start-up",
    "surface": "surface-mesh reconstruction time",
    "loops": "what one parallel loop costs on numba's threading layer at 1 and 2 threads",
}


def _available() -> dict[str, str]:
    found = {}
    for name, text in COMMANDS.items():
        if importlib.util.find_spec(f"fountain_sim.bench.{name}") is not None:
            found[name] = text
    return found


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    available = _available()
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: fountain_bench COMMAND [options]\n\ncommands:")
        for name, text in available.items():
            print(f"  {name:<12} {text}")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in available:
        print(f"fountain_bench: unknown command {name!r} (allowed: {', '.join(available)})", file=sys.stderr)
        return 2
    module = importlib.import_module(f"fountain_sim.bench.{name}")
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
