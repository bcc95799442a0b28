"""The water surface in fountain_bridge: real bridge processes on loopback DDS, real .rrd files.

The test process publishes a known cloud (a resting block of water on a lattice of the particle
spacing, plus a few spray particles high above) with the geometry marker that gives the particle
size, so the mesh the recording must hold is known: a closed box of the block's volume.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from fountain_sim.bench.pipeline import GEOMETRY, PARTICLE_RADIUS_M
from fountain_sim.ros import FIRST_CLOUD_LOG, GEOMETRY_TOPIC, PARTICLES_TOPIC, pointcloud
from fountain_sim.ros.sim_node import GEOMETRY_QOS, PARTICLES_QOS, geometry_markers, stamp
from fountain_sim.surface import SURFACE_SETTINGS

from .test_bridge import column, final_counts, recording, wait_for_match

BRIDGE = "/fountain_bridge"
LAUNCH = str(Path(__file__).resolve().parents[2] / "launch_scripts" / "fountain")
SPACING_M = 2.0 * PARTICLE_RADIUS_M
BLOCK = (20, 20, 10)  # particles per axis
SPRAY = np.array([[0.1, 0.1, 1.0], [0.3, -0.2, 1.2], [-0.2, 0.3, 0.9]])


def water_block() -> np.ndarray:
    """(N, 3) float32: the block (lower corner at the origin) and then the spray."""
    grid = np.stack(np.meshgrid(*[np.arange(n) for n in BLOCK], indexing="ij"), axis=-1).reshape(-1, 3)
    return np.concatenate([grid * SPACING_M, SPRAY]).astype(np.float32)


def publish(ros, bridges: list, clouds: list[np.ndarray], rate_hz: float) -> None:
    """The geometry (transient local), then ``clouds`` at ``rate_hz``, once every bridge listens reliably."""
    geometry = ros.node.create_publisher(MarkerArray, GEOMETRY_TOPIC, GEOMETRY_QOS)
    geometry.publish(geometry_markers(GEOMETRY, "fountain", PARTICLE_RADIUS_M))
    pub = ros.node.create_publisher(PointCloud2, PARTICLES_TOPIC, PARTICLES_QOS)
    for bridge in bridges:
        assert wait_for_match(bridge, "subscribed reliable"), bridge.log()
    t0 = time.monotonic()
    for i, positions in enumerate(clouds):
        time.sleep(max(0.0, t0 + i / rate_hz - time.monotonic()))
        zeros = np.zeros(len(positions), np.float32)
        header = Header(stamp=stamp(i / rate_hz), frame_id="fountain")
        pub.publish(pointcloud.encode(header, positions, np.zeros_like(positions), zeros + 1000.0, zeros, zeros))
    for bridge in bridges:
        assert bridge.wait_for_log("no cloud for", timeout=30), bridge.log()  # everything delivered is logged


def mapped(pid: int, name: str) -> bool:
    """Whether the process has a file of ``name`` (a package folder) mapped: its extensions are loaded."""
    return f"/{name}/" in Path(f"/proc/{pid}/maps").read_text()


def test_surface_reaches_the_recording_and_leaves_the_cloud_stream_alone(start_bridge, ros, tmp_path):
    """Two bridges on the same stream, surface on and off: the mesh is the block's closed surface,
    cleared when only spray comes; the off bridge records no surface and never loads its code; both
    log the same clouds."""
    on_rrd, off_rrd = tmp_path / "on.rrd", tmp_path / "off.rrd"
    on = start_bridge("-r", "__node:=bridge_on", "-p", f"rerun:=save:{on_rrd}", "-p", "surface:=true",
                      "-p", "surface_rate:=10.0")
    assert on.wait_for_log("surface ready", timeout=60), on.log()
    off = start_bridge("-r", "__node:=bridge_off", "-p", f"rerun:=save:{off_rrd}", "-p", "surface.iso:=0.4")
    water, spray = water_block(), SPRAY.astype(np.float32)
    publish(ros, [on, off], [water] * 60 + [spray] * 30, rate_hz=20.0)
    assert mapped(on.pid, "skimage") and not mapped(off.pid, "skimage") and not mapped(off.pid, "numba")
    assert "surface.iso ignored: the surface is off" in off.log()
    assert on.stop() == 0 and off.stop() == 0, on.log() + off.log()

    counts = {}
    for name, proc, rrd in (("on", on, on_rrd), ("off", off, off_rrd)):
        received, logged, dropped = final_counts(proc.log_path.read_text())
        sizes = [len(p) for p in column(recording(rrd)["/fountain/particles"], "Points3D:positions")]
        assert len(sizes) == logged and set(sizes) == {len(water), len(spray)}  # every particle, spray too
        counts[name] = logged
    # The surface does not hold the cloud stream up: about the same clouds get through. Its thread shares
    # the bridge's interpreter, so on a loaded machine it may cost a few (a mesh of this block takes about
    # 8 ms; one full CI run logged 84 clouds against 90), hence a tenth of slack.
    assert counts["on"] >= counts["off"] - max(2, counts["off"] // 10), counts

    assert not any(path.startswith("/fountain/surface") for path in recording(off_rrd))
    surface = recording(on_rrd)["/fountain/surface"]
    assert all(not static and {"sim_time", "step"} <= timelines for static, timelines, _ in surface)
    vertices = column(surface, "Mesh3D:vertex_positions")
    triangles = column(surface, "Mesh3D:triangle_indices")
    normals = column(surface, "Mesh3D:vertex_normals")
    assert len(vertices) >= 3 and len(triangles) == len(vertices) == len(normals)
    assert "surface meshes" in on.log_path.read_text()

    v, t, n = (np.asarray(x, dtype=np.float64) for x in (vertices[-1], triangles[-1], normals[-1]))
    t = t.astype(np.int64)
    volume = np.einsum("ij,ij->i", v[t[:, 0]], np.cross(v[t[:, 1]], v[t[:, 2]])).sum() / 6.0
    block_volume = np.prod(BLOCK) * SPACING_M ** 3  # each particle stands for one spacing cube
    assert volume == pytest.approx(block_volume, rel=0.05)
    top = (BLOCK[2] - 0.5) * SPACING_M  # iso 0.5: half a spacing above the top layer
    assert v[:, 2].max() == pytest.approx(top, abs=0.25 * SPACING_M)  # the spray is not in the mesh
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-3)
    top_normals = n[v[:, 2] > top - 0.1 * SPACING_M]
    assert len(top_normals) and (top_normals[:, 2] > 0.9).all()  # outward, up on the flat top
    # Only spray at the end: the surface is cleared (the latest entry on sim_time is a Clear, not a mesh).
    # Latest by time, not by place in the file: Rerun's batcher may write a Clear's chunk before the
    # chunk of a mesh logged earlier (seen once: the 2.9 s mesh after the 3.0 s Clear).
    entries = []  # (sim_time, is a Clear, is a mesh)
    for _, _, batch in surface:
        names, rows = batch.schema.names, batch.num_rows
        clear = batch.column("Clear:is_recursive").to_pylist() if "Clear:is_recursive" in names else [None] * rows
        mesh = (batch.column("Mesh3D:vertex_positions").to_pylist() if "Mesh3D:vertex_positions" in names
                else [None] * rows)
        entries += [(t, c is not None, m is not None)
                    for t, c, m in zip(batch.column("sim_time").to_pylist(), clear, mesh)]
    latest = max(entries, key=lambda e: e[0])
    assert latest[1] and not latest[2], sorted(entries)[-3:]


def test_surface_parameters_are_the_declared_surface_settings(start_bridge, ros, tmp_path):
    start_bridge("-p", f"rerun:=save:{tmp_path / 's.rrd'}", "-p", "surface:=true", "-p", "surface.iso:=0.3")
    names = ros.list_params(BRIDGE)
    assert {s.key for s in SURFACE_SETTINGS} | {"surface", "surface_rate"} <= set(names)
    assert ros.get_param(BRIDGE, "surface.iso") == pytest.approx(0.3)
    bad = ros.set_param(BRIDGE, "surface.iso", "2")
    assert not bad.successful and "surface.iso" in bad.reason and "[0.05, 0.95]" in bad.reason
    assert ros.get_param(BRIDGE, "surface.iso") == pytest.approx(0.3)
    assert ros.set_param(BRIDGE, "surface.min_cluster", "50").successful
    assert ros.set_param(BRIDGE, "surface_rate", "2").successful  # YAML int for a double
    fixed = ros.set_param(BRIDGE, "surface", "false")
    assert not fixed.successful and "read-only" in fixed.reason
    d, = ros.describe(BRIDGE, ["surface.resolution"])
    assert d.description and d.floating_point_range[0].to_value == 4.0


def test_a_bad_surface_setting_is_refused_at_start(start_bridge):
    bridge = start_bridge("-p", "surface:=true", "-p", "surface.resolution:=9.0", wait=False)
    assert bridge.popen.wait(timeout=60) == 2
    assert "surface.resolution" in bridge.log() and "[0.5, 4]" in bridge.log(), bridge.log()


def test_launch_surface_flag_shows_the_real_fountain_water(spawn, rerun_env, tmp_path):
    """``launch_scripts/fountain --surface``: the real simulation's basin water reaches the recording."""
    rrd = tmp_path / "launch.rrd"
    proc = spawn([LAUNCH, "--headless", "--surface", "--rerun", f"save:{rrd}"], name="fountain", env=rerun_env)
    assert proc.wait_for_log(FIRST_CLOUD_LOG, timeout=300), proc.log()
    assert proc.wait_for_log("surface ready", timeout=60) and proc.wait_for_log("receiving clouds", timeout=60), \
        proc.log()
    time.sleep(4.0)  # a few meshes at the default surface_rate
    assert proc.stop(timeout=30) == 0, proc.log_path.read_text()
    vertices = column(recording(rrd)["/fountain/surface"], "Mesh3D:vertex_positions")
    assert vertices and min(len(v) for v in vertices) > 100, proc.log_path.read_text()
    low = np.asarray(vertices[-1])[:, 2].min()
    assert -0.05 < low < 0.1  # the basin water's bottom, on the floor of the basin
