"""``fountain_bench realtime`` with the bridge at a lower CPU priority (docs/speed.md, *Sixteenth session*).

    python docs/experiments/nice_bridge.py NICE [fountain_bench realtime options]
    python docs/experiments/nice_bridge.py 10 --solver dfsph --threads 2 --step-speed closing --counts 1500 --refine 0

The same command as ``fountain_bench realtime``, but the bridge process starts under ``nice -n NICE``
(0: unchanged), so that where the two cores are contended the node's threads win: does the node keep
closer to real time when the bridge yields? Run NICE 0 and NICE 10 in turn.
"""
from __future__ import annotations

import sys

import fountain_sim.bench.realtime as realtime


def main() -> int:
    nice = int(sys.argv[1])
    launch = realtime.launch

    def launch_niced(argv, log):
        if argv[0] == "fountain_bridge" and nice:
            argv = ["nice", "-n", str(nice), *argv]
        return launch(argv, log)

    realtime.launch = launch_niced
    return realtime.main(sys.argv[2:])


if __name__ == "__main__":
    sys.exit(main())
