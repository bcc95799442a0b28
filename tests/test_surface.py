"""Water-surface reconstruction (fountain_sim.surface) on particle sets whose surface is known exactly."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from fountain_sim.settings import SettingError
from fountain_sim.surface import (BLOCK, SURFACE_SETTINGS, SurfaceMesh, SurfaceSettings, mesh_field,
                                  reconstruct_surface)

SPACING = 0.02  # [m], the scenes' default


def lattice(counts, spacing=SPACING, start=(0.0, 0.0, 0.0)):
    """Cell-centred cubic lattice: particle i sits at start + (i + 0.5) * spacing, so the particles'
    cubes exactly fill the box start .. start + counts * spacing."""
    axes = [start[a] + (np.arange(counts[a]) + 0.5) * spacing for a in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def ball(radius_spacings, center=(1.3, -0.7, 2.1)):
    """Lattice sites within ``radius_spacings`` of ``center`` (off the origin, off the lattice symmetry)."""
    n = 2 * radius_spacings + 2
    points = lattice((n, n, n), start=np.array(center) - n * SPACING / 2)
    return points[np.linalg.norm(points - center, axis=1) < radius_spacings * SPACING], np.array(center)


def test_ball_gives_a_closed_outward_mesh_holding_the_particle_volume():
    """A lattice ball 10 spacings in radius, meshed over several marching-cubes blocks.

    Volume tolerance 3 %: the kernel smooths the sphere, which moves its iso-surface inward by about
    sigma^2 / R_ball, sigma^2 = 0.091 R_kernel^2 = 0.36 spacing^2 being the per-axis variance of the
    (1 - r^2/R^2)^3 kernel; that is 0.036 spacing here, -1.1 % in volume. The rest is the lattice ball's
    own stair-stepped boundary (its volume is N spacing^3 but its shape is not quite a sphere).
    """
    points, center = ball(10)
    mesh = reconstruct_surface(points, SPACING)
    assert max(mesh.grid_shape) > BLOCK + 1, "the ball must span several blocks to test their welding"
    assert mesh.is_closed()
    particle_volume = points.shape[0] * SPACING ** 3
    assert mesh.volume() == pytest.approx(particle_volume, rel=0.03)
    assert mesh.vertices.dtype == np.float32 and mesh.normals.dtype == np.float32
    assert mesh.triangles.dtype == np.uint32 and mesh.triangles.max() < mesh.vertices.shape[0]
    radial = mesh.vertices - center
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0, atol=1e-5)
    # Outward and smooth: a lattice ball is a sphere only to within the lattice, so its normals are
    # within ~25 degrees of the radius (cos > 0.9), never backwards.
    assert np.einsum("ij,ij->i", mesh.normals, radial).min() > 0.9
    v = mesh.vertices[mesh.triangles].astype(np.float64)
    face_normals = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    vertex_normals = mesh.normals[mesh.triangles].mean(axis=1)
    assert (np.einsum("ij,ij->i", face_normals, vertex_normals) > 0).all(), "winding disagrees with normals"
    assert mesh.water.all()


def test_flat_basin_top_is_at_the_water_height():
    """A slab 5 spacings deep: the particles' cubes fill z in [0, 5 spacings], so the top is at 0.1 m.

    Tolerance 0.05 spacing: the field over a half-space of particles is, up to the lattice sum's small
    error, the half-space convolved with a symmetric kernel, whose 0.5 level is the half-space's boundary
    (iso = 0.5). Flatness to 0.03 spacing: a kernel two spacings wide still feels whether a grid point is
    above a particle column or between columns (measured ripple 0.018 spacing; 0.06 with 1.5 spacings).
    """
    points = lattice((60, 60, 5))
    mesh = reconstruct_surface(points, SPACING)
    v = mesh.vertices
    inner = (np.abs(v[:, 0] - 0.6) < 0.4) & (np.abs(v[:, 1] - 0.6) < 0.4)  # 0.2 m from the slab's sides
    top = v[inner & (v[:, 2] > 0.05), 2]
    assert top.size > 1000
    assert np.abs(top - 5 * SPACING).max() < 0.05 * SPACING
    assert top.max() - top.min() < 0.03 * SPACING
    bottom = v[inner & (v[:, 2] < 0.05), 2]
    assert np.abs(bottom).max() < 0.05 * SPACING
    assert mesh.is_closed()
    up = mesh.normals[inner & (v[:, 2] > 0.05)]
    assert up[:, 2].min() > 0.999


def test_isolated_spray_gives_no_surface():
    """Particles at least 3 kernel radii apart: every one is its own cluster, all spray."""
    grid = lattice((6, 6, 6), spacing=6 * SPACING)
    assert reconstruct_surface(grid, SPACING) is None
    # Even counted as water (min_cluster 1) a lone particle's field peaks at 1/n0, below the iso level.
    assert reconstruct_surface(grid, SPACING, SurfaceSettings(min_cluster=1)) is None


def test_small_clusters_are_spray_and_do_not_change_the_water():
    """A 2x2x2 drop (8 particles) is below min_cluster = 20; lowered to 8 it becomes a small mesh of its own."""
    points, center = ball(6)
    drop = lattice((2, 2, 2), start=center + [0.5, 0.0, 0.0])
    spray = center + np.array([[0.0, 0.0, 0.4], [0.0, 0.3, 0.3]])
    alone = reconstruct_surface(points, SPACING)
    mesh = reconstruct_surface(np.concatenate([points, drop, spray]), SPACING)
    assert mesh.water.sum() == points.shape[0] and not mesh.water[points.shape[0]:].any()
    assert mesh.volume() == pytest.approx(alone.volume(), rel=1e-6)
    with_drop = reconstruct_surface(np.concatenate([points, drop, spray]), SPACING, SurfaceSettings(min_cluster=8))
    assert with_drop.water.sum() == points.shape[0] + 8 and with_drop.is_closed()
    drop_volume = with_drop.volume() - alone.volume()
    assert 0.0 < drop_volume < 8 * SPACING ** 3


def test_empty_and_non_finite_input():
    assert reconstruct_surface(np.zeros((0, 3)), SPACING) is None
    assert reconstruct_surface(np.full((5, 3), np.nan), SPACING) is None
    points, _ = ball(6)
    broken = np.concatenate([points, [[np.nan, 0.0, 0.0], [np.inf, 1.0, 1.0]]]).astype(np.float32)
    mesh = reconstruct_surface(broken, SPACING)
    assert mesh.is_closed() and mesh.water.sum() == points.shape[0]


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="positions"):
        reconstruct_surface(np.zeros((4, 2)), SPACING)
    with pytest.raises(ValueError, match="particle_spacing"):
        reconstruct_surface(np.zeros((4, 3)), 0.0)
    with pytest.raises(ValueError, match="particle_spacing"):
        reconstruct_surface(np.zeros((4, 3)), float("nan"))


def test_settings_are_the_declared_ones():
    """SurfaceSettings takes exactly SURFACE_SETTINGS (so a node can derive its parameters from them)."""
    assert [s.key for s in SURFACE_SETTINGS] == [f"surface.{name}" for name in vars(SurfaceSettings())]
    assert SurfaceSettings.from_values({s.key: s.default for s in SURFACE_SETTINGS}) == SurfaceSettings()
    assert SurfaceSettings.from_values({"surface.iso": 0.4}).iso == 0.4
    points, _ = ball(6)
    assert reconstruct_surface(points, SPACING, {"surface.iso": 0.3}).volume() > reconstruct_surface(
        points, SPACING, SurfaceSettings(iso=0.7)).volume()
    with pytest.raises(SettingError, match="surface.resolution"):
        reconstruct_surface(points, SPACING, {"surface.resolution": 100.0})
    with pytest.raises(SettingError, match=r"surface\.iso.*allowed"):
        SurfaceSettings(iso=1.5)
    with pytest.raises(SettingError, match="surface.min_cluster"):
        SurfaceSettings.from_values({"surface.min_cluster": 2.5})
    with pytest.raises(SettingError, match="did you mean 'surface.smoothing'"):
        SurfaceSettings.from_values({"surface.smoothin": 2.0})


def test_grid_values_exactly_at_the_level_still_weld_closed():
    """A box field whose shell of grid points equals the iso level exactly (vertices would sit on grid
    points, where their grid edge is ambiguous); it spans two blocks per axis, so blocks must weld.
    Inside 2, shell 1 = level, outside 0: the surface lies within 0.1 % of a cell outside the shell,
    so the enclosed volume is the shell's box, 34^3 cells, plus at most 0.2 % (one nudge each side)."""
    field = np.zeros((50, 50, 50), np.float32)
    field[8:43, 8:43, 8:43] = 1.0
    field[9:42, 9:42, 9:42] = 2.0
    vertices, triangles, normals = mesh_field(field, 1.0)
    mesh = SurfaceMesh(vertices, triangles, normals, np.zeros(0, bool), field.shape, 1.0, {})
    assert mesh.is_closed()
    assert mesh.volume() == pytest.approx(34.0 ** 3, rel=2e-3)
    assert mesh.volume() > 34.0 ** 3


def test_disordered_particles_give_a_closed_mesh():
    """Uniformly random particles (splashing water is far from a lattice) make a rough field where
    marching cubes 33 adds vertices inside cubes; those must not be welded to edge vertices."""
    points = np.random.default_rng(1).uniform(-0.3, 0.3, (20000, 3))
    mesh = reconstruct_surface(points, SPACING)
    assert mesh.is_closed()
    assert mesh.volume() > 0
    assert np.isfinite(mesh.normals).all()


def test_benchmark_runs_and_rejects_bad_settings():
    """``fountain_bench surface`` as a real process: one row per set; an out-of-range setting is a clear error."""
    run = [sys.executable, "-c", "import sys; from fountain_sim.bench import main; sys.exit(main(sys.argv[1:]))",
           "surface", "--particles", "3000", "--repeats", "1"]
    done = subprocess.run(run, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    header, row = done.stdout.strip().splitlines()[-2:]
    assert "ms/mesh" in header and "grid" in header
    particles, _, water, grid, triangles, ms = row.split()[:6]
    assert 2500 < int(particles) < 3500 and 0 < int(water) < int(particles) and int(triangles) > 0
    assert len(grid.split("x")) == 3 and float(ms) > 0
    bad = subprocess.run(run + ["--iso", "2"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "surface.iso" in bad.stderr and "allowed" in bad.stderr
