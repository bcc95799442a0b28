"""A source patch of the engine against the engine as committed, whole runs alternating (docs/speed.md,
*Seventeenth session*).

    python docs/experiments/tree_ab.py docs/experiments/patches/fused_warm_starts.patch --rounds 2 -- \
        peers --solvers dfsph --no-peer --threads 2 --seconds 1.0

Exports the ``fountain_sim`` package as committed (``HEAD``) twice into a temporary directory, applies the patch (``git apply``;
one that no longer applies stops the script) to the second copy, and runs ``fountain_bench`` with the
given arguments in each copy in turn, ``--rounds`` times, each copy with its own numba cache (a first
run of each compiles, and is not counted). Prints each run's lines that hold results.

- ``patches/final_error_pass.patch``: the error pass that confirmed each DFSPH solve's last iteration,
  put back (the seventeenth session removed it: this patch is that change's "before").
- ``patches/fused_warm_starts.patch``: DFSPH's two warm starts applied while the pair rows are filled
  (``pairs._fill``: the divergence one to the velocities at once, the constant-density one as an
  acceleration the prediction takes off), instead of a correction pass each at the start of the solves.
- ``patches/density_tasks.patch``: the density pass's slabs dealt as four tasks a thread in each phase.
- ``patches/fused_pair_rows.patch``: DFSPH's pair rows filled by the density pass (``PairCache.rows_for``),
  each fluid pair once for both its entries, instead of by ``pairs._fill`` walking the lists again
  (eighteenth session; slower on the machine it was measured on).
- ``patches/wcsph_viscosity_apart.patch`` / ``patches/dfsph_viscosity_apart.patch``: the solver does not
  take the Laplacian viscosity over, so the effect's own pass over the lists runs again (the twentieth
  session's change, undone: its "before").
- ``patches/signed_indices.patch``: the neighbour indices that the pair loops read from memory index
  signed again (numba's negative-index wraparound before each load), the twenty-first session's
  ``kernels.slot`` undone: its "before".
- ``patches/row_walls.patch``: the density pass tests the walls in the grid's rows of cells around a
  particle again (each row cut at the reach left in x), instead of its half cell's walls
  (``boundary.half_cell_tables``): the twenty-second session's change, undone.
- ``patches/peers_closing_speeds.patch``: ``fountain_bench peers`` runs our DFSPH with ``time.step_speed:
  closing`` (nineteenth session; fewer, dearer steps, and the mean compression near the issue's 0.05 %).
- ``patches/layer_slabs.patch``: the density pass without its runs (``SLABS_RUNS``), on z or y slabs
  only; ``patches/round_robin_sweeps.patch``: the Gauss-Seidel sweep's slabs dealt round the threads
  again, without bands or runs; ``patches/before_runs.patch``: the engine as the twenty-eighth session
  found it (its changes' "before").
- ``patches/padded_rows.patch``: DFSPH's fluid pair rows padded with zero entries to blocks of eight,
  and the loops that sum over a row walked to the block's end (twenty-eighth session; dropped).
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: the lines of a ``fountain_bench`` report that hold results: table rows, the stage lines, ratios, and
#: ``realtime``'s rows (a count first)
KEEP = re.compile(r"^(\| (ours|SPlisHSPlasH)|ours |SPlisHSPlasH |(dfsph|wcsph) |\s+\d+[: ])")


def tree(base: Path, name: str, patch: Path | None) -> Path:
    """The package (and its data) as committed (``HEAD``) under ``base/name``, with ``patch`` applied."""
    root = base / name
    root.mkdir()
    archive = subprocess.run(["git", "archive", "HEAD", "fountain_sim"], cwd=ROOT, check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x"], cwd=root, input=archive, check=True)
    if patch is not None:
        subprocess.run(["git", "apply", str(patch.resolve())], cwd=root, check=True)
    return root


def run(root: Path, argv: list[str]) -> str:
    """``fountain_bench argv`` on the tree at ``root`` (run there: the interpreter's first path entry is
    the working directory, and it must find that tree's package, not the repository's)."""
    env = dict(os.environ, PYTHONPATH=f"{root}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    code = "import sys; from fountain_sim.bench import main; sys.exit(main(sys.argv[1:]))"
    out = subprocess.run([sys.executable, "-c", code, *argv], cwd=root, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"fountain_bench {' '.join(argv)} failed in {root}:\n{out.stdout}\n{out.stderr}")
    return out.stdout


def split_at_dashes(argv: list[str]) -> tuple[list[str], list[str]]:
    """(the script's own arguments, ``fountain_bench``'s after ``--``) of a command line without its name."""
    if "--" not in argv:
        return argv, []
    return argv[:argv.index("--")], argv[argv.index("--") + 1:]


def main() -> None:
    own, argv = split_at_dashes(sys.argv[1:])
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0], usage="%(prog)s PATCH [--rounds R] -- ARGS")
    parser.add_argument("patch", type=Path)
    parser.add_argument("--rounds", type=int, default=2)
    args = parser.parse_args(own)
    if not argv:
        parser.error("give fountain_bench's arguments after --")
    with tempfile.TemporaryDirectory(prefix="tree_ab_") as tmp:
        trees = {"as committed": tree(Path(tmp), "base", None), "patched": tree(Path(tmp), "patched", args.patch)}
        for root in trees.values():  # compile each tree's kernels once
            run(root, argv)
        for r in range(args.rounds):
            for name, root in trees.items():
                lines = [line for line in run(root, argv).splitlines() if KEEP.match(line) or "load average" in line]
                print(f"round {r + 1}, {name}:")
                for line in lines:
                    print("   ", line)


if __name__ == "__main__":
    main()
