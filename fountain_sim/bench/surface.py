"""``fountain_bench surface``: milliseconds per surface mesh on fountain-like particle sets.

Each set is a basin (a disc of water 0.5 m in radius, 0.1 m deep), five jet columns standing in it
(0.03 m in radius, 0.6 to 1.0 m tall) and 2 % spray scattered above; the particle spacing is chosen so
that the set has about the requested number of particles. Lattice positions get a random offset of
0.1 spacing, as SPH particles are never on a perfect lattice.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from fountain_sim.settings import SettingError
from fountain_sim.surface import SURFACE_SETTINGS, SurfaceSettings, reconstruct_surface

BASIN_RADIUS, BASIN_DEPTH = 0.5, 0.1  # [m]
JETS = [((0.0, 0.0), 1.0)] + [((0.3 * np.cos(a), 0.3 * np.sin(a)), 0.6) for a in np.arange(4) * np.pi / 2]
JET_RADIUS = 0.03  # [m]
SPRAY_FRACTION = 0.02


def fountain_particles(spacing: float, seed: int = 0) -> np.ndarray:
    """(N,3) positions [m] of a basin slab plus jet columns plus spray, ``spacing`` [m] apart."""
    rng = np.random.default_rng(seed)
    ax = np.arange(-BASIN_RADIUS, BASIN_RADIUS + 1e-9, spacing)
    x, y = np.meshgrid(ax, ax, indexing="ij")
    disc = np.hypot(x, y) <= BASIN_RADIUS
    layers = (np.arange(int(round(BASIN_DEPTH / spacing))) + 0.5) * spacing
    parts = [np.column_stack([np.tile(x[disc], layers.size), np.tile(y[disc], layers.size),
                              np.repeat(layers, disc.sum())])]
    for (cx, cy), height in JETS:
        column = np.hypot(x - cx, y - cy) <= JET_RADIUS
        zs = np.arange(BASIN_DEPTH + 0.5 * spacing, BASIN_DEPTH + height, spacing)
        parts.append(np.column_stack([np.tile(x[column], zs.size), np.tile(y[column], zs.size),
                                      np.repeat(zs, column.sum())]))
    water = np.concatenate(parts)
    water += rng.uniform(-0.1, 0.1, water.shape) * spacing
    spray = rng.uniform([-BASIN_RADIUS, -BASIN_RADIUS, BASIN_DEPTH + 0.1], [BASIN_RADIUS, BASIN_RADIUS, 1.2],
                        (int(SPRAY_FRACTION * water.shape[0]), 3))
    return np.concatenate([water, spray])


def spacing_for(count: int) -> float:
    """The spacing [m] that gives about ``count`` particles (N scales as spacing^-3)."""
    spacing = 0.02
    for _ in range(3):
        spacing *= (fountain_particles(spacing).shape[0] / count) ** (1.0 / 3.0)
    return spacing


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="fountain_bench surface", description=__doc__.splitlines()[0])
    parser.add_argument("--particles", type=int, nargs="+", default=[10_000, 50_000])
    parser.add_argument("--repeats", type=int, default=10, help="meshes per set; the median is printed")
    for s in SURFACE_SETTINGS:  # --resolution, --iso, ...: one option per declared setting
        parser.add_argument(f"--{s.key.removeprefix('surface.').replace('_', '-')}", dest=s.key,
                            type=float if s.kind == "float" else int, default=s.default,
                            help=f"{s.description} (default {s.default})")
    args = vars(parser.parse_args(argv))
    try:
        settings = SurfaceSettings.from_values({s.key: args[s.key] for s in SURFACE_SETTINGS})
    except SettingError as error:
        print(f"fountain_bench surface: {error}", file=sys.stderr)
        return 2
    reconstruct_surface(fountain_particles(0.04), 0.04, settings)  # compile (or load the numba cache)
    print(f"{'particles':>9} {'spacing_m':>9} {'water':>7} {'grid':>15} {'triangles':>9} {'ms/mesh':>8}  "
          "stages ms (clusters/splat/march/weld)")
    for count in args["particles"]:
        spacing = spacing_for(count)
        positions = fountain_particles(spacing).astype(np.float32)
        times, stages = [], []
        for _ in range(args["repeats"]):
            t0 = time.perf_counter()
            mesh = reconstruct_surface(positions, spacing, settings)
            times.append(time.perf_counter() - t0)
            stages.append([mesh.stage_s[k] for k in ("clusters", "splat", "march", "weld")])
        stage_ms = "/".join(f"{1e3 * v:.1f}" for v in np.median(stages, axis=0))
        grid = "x".join(str(n) for n in mesh.grid_shape)
        print(f"{positions.shape[0]:>9} {spacing:>9.4f} {int(mesh.water.sum()):>7} {grid:>15} "
              f"{mesh.triangles.shape[0]:>9} {1e3 * np.median(times):>8.1f}  {stage_ms}")
    return 0
