"""Where the cores go while ``fountain_bench realtime`` runs the node and the bridge (docs/speed.md,
*Seventeenth session*).

    python docs/experiments/cpu_threads.py --wait 9 --window 4 -- \
        realtime --solver dfsph --threads 2 --step-speed closing --counts 1500 --refine 0

Starts ``fountain_bench`` with the given arguments, and ``--wait`` seconds later (inside its measured
window: the node has been launched and runs) samples the CPU time of every thread of the processes it
started and of itself (``/proc/PID/task/TID/stat``) over ``--window`` seconds. Prints each thread's
share of a core, then the benchmark's result lines. Linux only.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

from tree_ab import split_at_dashes

NAMES = ("fountain_bench", "fountain_sim", "fountain_bridge")
TICKS = os.sysconf("SC_CLK_TCK")


def threads() -> dict[tuple[str, int, int, str], int]:
    """(program, pid, tid, thread name) -> CPU ticks so far, for every thread of the NAMES processes."""
    out = {}
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            argv = (proc / "cmdline").read_bytes().split(b"\0")
            program = next((n for n in NAMES if any(a.endswith(n.encode()) for a in argv[:2])), None)
            if program is None:
                continue
            for task in (proc / "task").iterdir():
                stat = (task / "stat").read_text()
                name = stat[stat.index("(") + 1:stat.rindex(")")]
                fields = stat.rsplit(")", 1)[1].split()
                out[(program, int(proc.name), int(task.name), name)] = int(fields[11]) + int(fields[12])
        except (OSError, ValueError):
            continue  # a process or thread that ended meanwhile
    return out


def main() -> None:
    own, argv = split_at_dashes(sys.argv[1:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], usage="%(prog)s [--wait S] [--window S] -- ARGS")
    parser.add_argument("--wait", type=float, default=9.0)
    parser.add_argument("--window", type=float, default=4.0)
    args = parser.parse_args(own)
    if not argv:
        parser.error("give fountain_bench's arguments after --")
    bench = subprocess.Popen(["fountain_bench", *argv], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    time.sleep(args.wait)
    before, t0 = threads(), time.monotonic()
    time.sleep(args.window)
    after, t1 = threads(), time.monotonic()
    output = bench.communicate()[0]
    shares = sorted(((after[k] - before[k]) / TICKS / (t1 - t0), k) for k in after if k in before)
    print(f"share of a core per thread over {t1 - t0:.1f} s ({args.wait:g} s after the start):")
    for share, (program, pid, tid, name) in reversed(shares):
        if share >= 0.005:
            print(f"  {100 * share:6.1f} %  {program} (pid {pid}) thread {tid} {name!r}")
    print(f"  {100 * sum(s for s, _ in shares):6.1f} %  in all")
    print(output.rstrip())


if __name__ == "__main__":
    main()
