"""The ``fountain_bridge`` node: shows a particle PointCloud2, SimStats and scene markers in Rerun.

It depends on messages only (never on the engine), so it shows any PointCloud2 topic (``topic``).

Never behind. The cloud subscription callback only keeps the newest message (and counts the one it
replaces as dropped); a separate logging thread takes the newest cloud whenever it is free, colours
it and logs it, at most ``max_rate`` times a second. Stats and geometry are queued for the same
thread (Rerun's time cursor is per thread, so every ``log`` happens there). The cloud subscription
is KEEP_LAST 1, reliable when all publishers are (the simulation node's are), else best effort.

Rerun layout (z-up, like the simulation):
- ``fountain/particles`` Points3D, colours from the ``color_by`` field through a colormap, radii the
  particle radius (from the geometry's ``particle`` marker, or ``point_radius``);
- ``fountain/trails`` LineStrips3D, when ``trails``: for a sample of particles, their last
  ``trails.length`` positions one cloud period apart. PointCloud2 carries no particle identity, so
  the positions are reconstructed backwards along the ballistic path from position, velocity and
  ``trails.gravity``: x(t - s) = x - v s + g s^2 / 2;
- ``fountain/surface`` Mesh3D, when ``surface``: the water surface (``fountain_sim.surface``: spray
  clusters left out, colour field splatted on a grid, marching cubes, smooth outward normals) of the
  newest cloud, for particles 2 x the particle radius apart; cleared when a cloud has no water body.
  ``fountain/particles`` keeps every particle, so spray stays visible as points (the opaque surface
  hides the ones inside the water);
- ``fountain/geometry/<ns>/<id>`` the MarkerArray, static;
- ``stats/...`` SimStats as time series, ``stats/bridge/...`` this node's own delivery numbers.
Timelines: ``sim_time`` (the message stamps) and ``step`` (the newest SimStats step; 0 before any).

Sinks (parameter ``rerun``): ``spawn`` a native viewer (default when a display exists), ``serve``
the gRPC server and web viewer on 127.0.0.1 by starting the ``rerun`` binary (default when
headless; prints the URL), ``save:PATH`` an .rrd file, ``connect:URL`` a running viewer. While no
viewer is reachable it says so, drops clouds (counted) and retries; on reconnecting it sends the
blueprint and geometry again. If the publisher stops or restarts it waits and goes on.
SIGINT/SIGTERM: flush the recording (the .rrd footer too), exit 0.

The surface is an effect asked for (``surface:=true``, read-only): off, its module (scikit-image,
SciPy, numba) is never imported. On, a thread of its own takes the newest cloud's positions at most
``surface_rate`` times a second and meshes them; clouds that come while it works are simply not
meshed (never queued), and the logging thread only hands it a reference, so the cloud stream does
not wait for it. Only that thread runs the surface's numba kernels. Its settings (``surface.iso``,
...) are the declarations in ``fountain_sim.surface.SURFACE_SETTINGS``, declared only when on.
"""
from __future__ import annotations

import ctypes
import faulthandler
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import urllib.parse
from collections import deque
from typing import Any

import numpy as np
import rclpy
import rerun as rr
import rerun.blueprint as rrb
from fountain_msgs.msg import SimStats
from rcl_interfaces.msg import SetParametersResult
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import UInt64
from visualization_msgs.msg import Marker, MarkerArray

from ..settings import Setting, SettingError, SettingGroup
from . import BRIDGE_NODE_NAME, GEOMETRY_TOPIC, PARTICLE_MARKER_NS, PARTICLES_TOPIC, STATS_TOPIC, params, pointcloud

COLOR_FIELDS = ("speed", "density", "pressure", "age")
SINK_FORMS = "auto | spawn | serve | save:PATH | connect:URL"

SETTINGS = SettingGroup([
    Setting("topic", "str", PARTICLES_TOPIC, "sensor_msgs/PointCloud2 topic to show", live=False),
    Setting("stats_topic", "str", STATS_TOPIC, "fountain_msgs/SimStats topic shown as time series", live=False),
    Setting("geometry_topic", "str", GEOMETRY_TOPIC, "visualization_msgs/MarkerArray (transient-local) "
            "topic shown as static geometry", live=False),
    Setting("rerun", "str", "auto", f"where the recording goes: {SINK_FORMS}; auto is spawn when a display "
            "exists, else serve", live=False),
    Setting("serve.grpc_port", "int", 9876, "gRPC port of the served viewer (rerun: serve), on 127.0.0.1",
            minimum=1, maximum=65535, live=False),
    Setting("serve.web_port", "int", 9090, "HTTP port of the served web viewer (rerun: serve), on 127.0.0.1",
            minimum=1, maximum=65535, live=False),
    Setting("color_by", "str", "speed", "point field the colormap shows", choices=COLOR_FIELDS),
    Setting("color_range", "float[]", [0.0, 0.0], "field values at the two ends of the colormap; "
            "[0, 0]: automatic (2nd..98th percentile, smoothed)", length=2),
    Setting("point_radius", "float", 0.0, "drawn particle radius; 0: the particle size from the geometry "
            "topic, else 0.01 m", unit="m", minimum=0.0, maximum=1.0),
    Setting("trails", "bool", False, "draw trails (fountain/trails) for a sample of particles"),
    Setting("trails.length", "int", 8, "positions per trail, one cloud period apart", minimum=2, maximum=200),
    Setting("trails.count", "int", 400, "particles that get a trail", minimum=1, maximum=100_000),
    Setting("trails.gravity", "float[]", [0.0, 0.0, -9.81], "gravity the trails are traced back with",
            unit="m/s^2", length=3),
    Setting("max_rate", "float", 60.0, "most clouds logged per second (newer ones replace waiting ones)",
            unit="Hz", minimum=0.1, maximum=1000.0),
    Setting("surface", "bool", False, "show the water surface (fountain/surface, a mesh) computed on a thread "
            "of its own; off: costs nothing", live=False),
    Setting("surface_rate", "float", 5.0, "most surface meshes per second, each from the newest cloud (late ones "
            "are dropped, not queued)", unit="Hz", minimum=0.1, maximum=60.0),
    Setting("report_period", "float", 10.0, "how often delivery and drops are reported (log line, "
            "~/dropped_frames, stats/bridge)", unit="s", minimum=0.5, maximum=3600.0),
])

#: A cloud topic silent this long is reported as stopped (it resumes by itself when data comes back).
STALE_S = 3.0
#: Seconds between reachability probes of the viewer, and between retries while it is unreachable.
PROBE_S = 1.0
RETRY_S = 2.0
FALLBACK_RADIUS_M = 0.01
#: Water surface colour (sRGBA), opaque: Rerun does not sort transparent triangles by depth.
WATER_RGBA = (150, 195, 240, 255)

#: Viridis at ten evenly spaced points (sRGB); the 256-entry table is interpolated from them.
_VIRIDIS = np.array([(68, 1, 84), (72, 40, 120), (62, 74, 137), (49, 104, 142), (38, 130, 142),
                     (31, 158, 137), (53, 183, 121), (109, 205, 89), (180, 222, 44), (253, 231, 37)], float)
COLORMAP = np.stack([np.interp(np.linspace(0, 1, 256), np.linspace(0, 1, len(_VIRIDIS)), _VIRIDIS[:, c])
                     for c in range(3)], axis=1).round().astype(np.uint8)
#: The same table packed as Rerun stores colours (0xRRGGBBAA): one uint32 a point, nothing to convert.
COLORMAP_PACKED = ((COLORMAP[:, 0].astype(np.uint32) << 24) | (COLORMAP[:, 1].astype(np.uint32) << 16)
                   | (COLORMAP[:, 2].astype(np.uint32) << 8) | np.uint32(255))

#: SimStats field -> entity path under ``stats/`` (grouped as the blueprint shows them).
STATS_SERIES = {
    "particles_alive": "particles/alive", "particles_emitted": "particles/emitted",
    "particles_recycled": "particles/recycled", "particles_capacity": "particles/capacity",
    "density_error_mean": "density_error/mean", "density_error_max": "density_error/max",
    "max_speed": "motion/max_speed", "kinetic_energy": "motion/kinetic_energy",
    "real_time_factor": "timing/real_time_factor", "dt": "timing/dt", "step_wall_time": "timing/step_wall_time",
    "solver_iterations": "solver/iterations", "rollbacks": "solver/rollbacks", "clamp_count": "solver/clamp_count",
}

# Newest only. Best effort until the publishers are known (it matches any); see _match_publishers.
CLOUD_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
STATS_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT,
                       durability=DurabilityPolicy.VOLATILE)
GEOMETRY_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


def parse_sink(text: str, environ=os.environ) -> tuple[str, str]:
    """``rerun`` parameter -> (kind, argument); ``auto`` resolves by the display. Raises SettingError."""
    text = text.strip()
    if text == "auto":
        text = "spawn" if environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY") else "serve"
    kind, _, arg = text.partition(":")
    if kind in ("spawn", "serve") and not arg:
        return kind, ""
    if kind == "save" and arg:
        folder = os.path.dirname(os.path.abspath(arg))
        if not os.path.isdir(folder):
            raise SettingError("rerun", f"save: folder {folder!r} does not exist", SINK_FORMS)
        return kind, arg
    if kind == "connect":
        url = arg or "rerun+http://127.0.0.1:9876/proxy"
        if not url.startswith(("rerun://", "rerun+http://", "rerun+https://")):
            raise SettingError("rerun", f"connect: {url!r} is not a rerun://, rerun+http:// or rerun+https:// URL",
                               SINK_FORMS)
        return kind, url
    raise SettingError("rerun", f"unknown sink {text!r}", SINK_FORMS)


def web_viewer_url(web_port: int, grpc_port: int) -> str:
    proxy = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    return f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(proxy, safe='')}"


def blueprint() -> rrb.Blueprint:
    """The 3D view beside the time series (particles and density error on top, the rest in tabs)."""
    def series(name: str, origin: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(name=name, origin=f"/stats/{origin}")

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="fountain", origin="/fountain"),
            rrb.Vertical(series("particles", "particles"), series("density error", "density_error"),
                         rrb.Tabs(series("motion", "motion"), series("timing", "timing"),
                                  series("solver", "solver"), series("bridge", "bridge"))),
            column_shares=[3, 2]),
        rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed"))


def colors_of(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """(N,) packed RGBA colormap colours of ``values`` mapped linearly from [lo, hi] onto the table."""
    scale = (len(COLORMAP) - 1) / (hi - lo) if hi > lo else 0.0
    x = np.subtract(values, lo, dtype=np.float32)
    x *= scale
    np.clip(x, 0, len(COLORMAP) - 1, out=x)
    return COLORMAP_PACKED[x.astype(np.uint8)]


def percentile_range(values: np.ndarray) -> tuple[float, float]:
    """2nd and 98th percentile of ``values``, from about 4096 of them (plenty for a colour scale)."""
    lo, hi = np.percentile(values[:: max(1, len(values) // 4096)], [2.0, 98.0])
    return float(lo), float(hi)


def trail_strips(positions: np.ndarray, velocities: np.ndarray, count: int, length: int, period_s: float,
                 gravity: np.ndarray) -> np.ndarray:
    """(M, length, 3) ballistic back-traces of every (N / count)-th particle; see the module docstring."""
    rows = slice(None, None, max(1, len(positions) // count))
    p, v = positions[rows], velocities[rows]
    s = (np.arange(length, dtype=np.float32) * period_s)[None, :, None]
    return (p[:, None, :] - v[:, None, :] * s + 0.5 * gravity.astype(np.float32) * s * s).astype(np.float32)


def _rotate(points: np.ndarray, q) -> np.ndarray:
    """``points`` (N, 3) rotated by the unit quaternion ``q`` (geometry_msgs/Quaternion)."""
    u = np.array([q.x, q.y, q.z], float)
    w = q.w if (q.x, q.y, q.z, q.w) != (0.0, 0.0, 0.0, 0.0) else 1.0
    t = 2.0 * np.cross(u, points)
    return points + w * t + np.cross(u, t)


def marker_archetype(m: Marker):
    """The Rerun archetype drawing one marker (in the marker's frame), or None for unsupported types.

    Markers with alpha < 0.5 are drawn as wireframes: Rerun has no depth-sorted transparency.
    """
    color = [m.color.r, m.color.g, m.color.b, 1.0 if m.color.a >= 0.5 else max(m.color.a, 0.2)]
    fill = "Solid" if m.color.a >= 0.5 else "MajorWireframe"
    pos = [m.pose.position.x, m.pose.position.y, m.pose.position.z]
    o = m.pose.orientation
    quat = rr.Quaternion(xyzw=[o.x, o.y, o.z, o.w] if (o.x, o.y, o.z, o.w) != (0, 0, 0, 0) else [0, 0, 0, 1])
    half = [m.scale.x / 2, m.scale.y / 2, m.scale.z / 2]
    if m.type == Marker.CUBE:
        return rr.Boxes3D(centers=[pos], half_sizes=[half], quaternions=[quat], colors=[color], fill_mode=fill)
    if m.type == Marker.SPHERE:
        return rr.Ellipsoids3D(centers=[pos], half_sizes=[half], quaternions=[quat], colors=[color], fill_mode=fill)
    if m.type == Marker.CYLINDER:
        return rr.Cylinders3D(centers=[pos], lengths=[m.scale.z], radii=[m.scale.x / 2], quaternions=[quat],
                              colors=[color], fill_mode=fill)
    points = np.array([[p.x, p.y, p.z] for p in m.points], float).reshape(-1, 3)
    points = _rotate(points, o) + pos
    colors = [[c.r, c.g, c.b, c.a] for c in m.colors] if len(m.colors) == len(m.points) else [color]
    if m.type == Marker.LINE_STRIP:
        return rr.LineStrips3D([points], radii=[m.scale.x / 2], colors=[color])
    if m.type == Marker.LINE_LIST:
        return rr.LineStrips3D(points[: len(points) // 2 * 2].reshape(-1, 2, 3), radii=[m.scale.x / 2],
                               colors=[color])
    if m.type in (Marker.POINTS, Marker.SPHERE_LIST, Marker.CUBE_LIST):
        return rr.Points3D(points, radii=[m.scale.x / 2], colors=colors)
    if m.type == Marker.TRIANGLE_LIST:
        return rr.Mesh3D(vertex_positions=points[: len(points) // 3 * 3],
                         vertex_colors=colors if len(colors) > 1 else None, albedo_factor=color)
    return None


class Sink:
    """The Rerun recording and its sink; knows whether a viewer is reachable and reconnects."""

    def __init__(self, kind: str, arg: str, grpc_port: int, web_port: int, logger):
        self.kind, self.arg, self.log = kind, arg, logger
        self.grpc_port, self.web_port = grpc_port, web_port
        self.rec = rr.RecordingStream("fountain_sim")
        self.server: subprocess.Popen | None = None
        self.connected = False
        self._next_probe = 0.0
        self._said_unreachable = False
        if kind == "save":
            self.rec.save(arg, default_blueprint=blueprint())
            self.connected = True
            self.log.info(f"recording to {os.path.abspath(arg)}")

    def url(self) -> str:
        if self.kind == "connect":
            return self.arg
        port = self.grpc_port if self.kind == "serve" else 9876
        return f"rerun+http://127.0.0.1:{port}/proxy"

    def ready(self) -> bool:
        """True when data can go out now; probes and (re)connects at most every PROBE_S/RETRY_S."""
        if self.kind == "save":
            return True
        now = time.monotonic()
        if now < self._next_probe:
            return self.connected
        self._next_probe = now + PROBE_S
        reachable = self._reachable()
        if reachable and not self.connected:
            self.rec.connect_grpc(self.url(), default_blueprint=blueprint())
            self.rec.send_blueprint(blueprint())
            self.connected = True
            self._said_unreachable = False
            self.log.info(f"connected to the Rerun viewer at {self.url()}")
            if self.kind == "serve":
                self.log.info(f"web viewer: {web_viewer_url(self.web_port, self.grpc_port)}")
        elif not reachable:
            if self.connected or not self._said_unreachable:
                self.log.warning(f"no Rerun viewer reachable at {self.url()}; retrying every {RETRY_S:g} s "
                                 f"(clouds are dropped meanwhile)")
                self._said_unreachable = True
            self.connected = False
            self._next_probe = now + RETRY_S
            self._start_viewer()
        return self.connected

    def _reachable(self) -> bool:
        if self.kind == "serve" and (self.server is None or self.server.poll() is not None):
            return False
        parts = urllib.parse.urlsplit(self.url())
        try:
            with socket.create_connection((parts.hostname, parts.port or 443), timeout=0.5):
                return True
        except OSError:
            return False

    def _start_viewer(self) -> None:
        if self.kind == "spawn":
            try:
                self.rec.spawn(connect=False)
            except Exception as e:  # no viewer binary, no display: say why, retry later
                self.log.warning(f"could not spawn the Rerun viewer: {e}")
        elif self.kind == "serve" and (self.server is None or self.server.poll() is not None):
            exe = rerun_binary()
            if exe is None:
                self.log.error("no rerun binary (it comes with rerun-sdk as rerun_cli/rerun)")
                return
            argv = [exe, "--bind", "127.0.0.1", "--serve-web", "--port", str(self.grpc_port),
                    "--web-viewer-port", str(self.web_port), "--hide-welcome-screen"]
            self.server = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                           preexec_fn=_die_with_parent)
            self.log.info(f"started the Rerun server: {' '.join(argv)}")

    def close(self) -> None:
        """Flush everything logged (for save: the file is complete with its footer), then disconnect."""
        try:
            self.rec.flush(timeout_sec=10.0)
        except Exception as e:
            self.log.warning(f"flushing the recording: {e}")
        self.rec.disconnect()
        if self.server is not None and self.server.poll() is None:
            self.server.terminate()
            try:
                self.server.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.server.kill()


def rerun_binary() -> str | None:
    """The rerun executable itself. Not the ``rerun`` console script: that is a Python wrapper which
    runs the binary as its child, so stopping the wrapper would leave the server running."""
    path = os.environ.get("RERUN_CLI_PATH")
    if not path:
        import rerun_cli

        path = os.path.join(os.path.dirname(rerun_cli.__file__), "rerun")
    return path if os.access(path, os.X_OK) else shutil.which("rerun")


try:
    _LIBC = ctypes.CDLL("libc.so.6", use_errno=True)
except OSError:  # not glibc: the served viewer then outlives a killed bridge
    _LIBC = None


def _die_with_parent() -> None:
    """In the served viewer's child process: get SIGTERM when the bridge dies, even by SIGKILL."""
    if _LIBC is not None:
        _LIBC.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


class BridgeNode(params.SettingParameters, Node):
    """See the module docstring. Raises ``SettingError`` at construction for a bad parameter."""

    def __init__(self, **kwargs):
        super().__init__(BRIDGE_NODE_NAME, **kwargs)
        given = {name: p.value for name, p in getattr(self, "_parameter_overrides", {}).items()}
        surface_on = params.from_ros(SETTINGS.get("surface"), given["surface"]) if "surface" in given else False
        self._surface = None  # the fountain_sim.surface module, imported only when the surface is on
        self.settings = SETTINGS
        if surface_on:
            from .. import surface

            self._surface = surface
            self.settings = SettingGroup([*SETTINGS, *surface.SURFACE_SETTINGS])
        self.cfg = {s.key: params.from_ros(s, given[s.key]) if s.key in given else s.default
                    for s in self.settings}
        for s in self.settings:
            self.declare_parameter(s.key, params.to_parameter(s, self.cfg[s.key]).value, params.descriptor(s),
                                   ignore_override=True)
        ignored = sorted(k for k in given if k.startswith("surface.") and k not in self.settings)
        if ignored:
            self.get_logger().warning(f"{', '.join(ignored)} ignored: the surface is off (surface:=true turns it on)")
        self.add_on_set_parameters_callback(self._on_set)
        kind, arg = parse_sink(self.cfg["rerun"])
        self.sink = Sink(kind, arg, self.cfg["serve.grpc_port"], self.cfg["serve.web_port"], self.get_logger())

        self._lock = threading.Condition()
        self._cloud: PointCloud2 | None = None
        self._stats: deque = deque(maxlen=100)
        self._markers: MarkerArray | None = None
        self._stop = threading.Event()
        self.received = self.logged = self.dropped = 0
        self._last_cloud_wall = None
        self._last_stamp = None
        self._period = 1.0 / 30.0
        self._range = None
        self._step = 0
        self._radius = None
        self._geometry_paths: set[str] = set()
        self._statics_sent = False
        self._last_markers: MarkerArray | None = None
        self._trails_shown = False
        self._silent = False
        self._warned: set[str] = set()
        self._surface_job = None  # (positions, stamp) of the newest logged cloud, for the surface thread
        self._mesh = None  # (SurfaceMesh | None, stamp) made by the surface thread, for the logging thread
        self._surface_shown = False
        self.meshes = 0
        self._mesh_s = 0.0  # wall seconds of the meshes made so far

        topic = self.cfg["topic"]
        self._cloud_sub = self.create_subscription(PointCloud2, topic, self._on_cloud, CLOUD_QOS)
        self.create_timer(PROBE_S, self._match_publishers)
        self.create_subscription(SimStats, self.cfg["stats_topic"], self._on_stats, STATS_QOS)
        self.create_subscription(MarkerArray, self.cfg["geometry_topic"], self._on_markers, GEOMETRY_QOS)
        self._pub_dropped = self.create_publisher(UInt64, "~/dropped_frames", 10)
        self.get_logger().info(f"waiting for clouds on {self.resolve_topic_name(topic)}")
        self._thread = threading.Thread(target=self._run, name="rerun-logger", daemon=True)
        self._thread.start()
        self._surface_thread = None
        if self._surface is not None:
            self._surface_thread = threading.Thread(target=self._run_surface, name="surface", daemon=True)
            self._surface_thread.start()

    # ------------------------------------------------------------------ parameters
    def parameter_setting(self, name: str):
        """The declaration behind a bridge parameter (``params.SettingParameters`` validates every set)."""
        return self.settings.get(name) if name in self.settings else None

    def _on_set(self, parameter_list: list[Parameter]) -> SetParametersResult:
        with self._lock:
            for p in parameter_list:
                if p.name in self.settings:
                    self.cfg[p.name] = list(p.value) if self.settings.get(p.name).kind == "float[]" else p.value
                    if p.name == "color_by":
                        self._range = None
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------------ subscriptions (executor thread)
    def _match_publishers(self) -> None:
        """Subscribe reliably when every cloud publisher is reliable, else best effort.

        Best effort matches any publisher, but large clouds over a busy loopback then lose a fragment
        and with it the whole cloud; a reliable reader gets lost fragments resent. KEEP_LAST 1 on both
        sides keeps it newest-only either way.
        """
        infos = self.get_publishers_info_by_topic(self.cfg["topic"])
        if not infos:
            return
        reliable = all(i.qos_profile.reliability == ReliabilityPolicy.RELIABLE for i in infos)
        want = ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT
        if self._cloud_sub.qos_profile.reliability != want:
            self.destroy_subscription(self._cloud_sub)
            qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=want,
                             durability=DurabilityPolicy.VOLATILE)
            self._cloud_sub = self.create_subscription(PointCloud2, self.cfg["topic"], self._on_cloud, qos)
            self.get_logger().info(f"subscribed {'reliable' if reliable else 'best effort'} to match the "
                                   f"publishers of {self.resolve_topic_name(self.cfg['topic'])}")

    def _on_cloud(self, msg: PointCloud2) -> None:
        with self._lock:
            self.received += 1
            if self._cloud is not None:
                self.dropped += 1
            self._cloud = msg
            self._lock.notify_all()  # the logging thread and the surface thread wait on it

    def _on_stats(self, msg: SimStats) -> None:
        with self._lock:
            self._stats.append(msg)
            self._lock.notify_all()  # the logging thread and the surface thread wait on it

    def _on_markers(self, msg: MarkerArray) -> None:
        with self._lock:
            self._markers = msg
            self._lock.notify_all()  # the logging thread and the surface thread wait on it

    # ------------------------------------------------------------------ logging thread
    def _run(self) -> None:
        log = self.get_logger()
        next_log = time.monotonic()
        next_report = next_log + self.cfg["report_period"]
        window = (time.monotonic(), 0, 0, 0)  # (wall, received, logged, dropped) at the report start
        while not self._stop.is_set():
            with self._lock:
                self._lock.wait_for(lambda: self._stop.is_set() or self._cloud is not None or self._stats
                                    or self._markers is not None or self._mesh is not None, timeout=0.5)
                ready = self._cloud is not None and time.monotonic() >= next_log
                cloud = self._cloud if ready else None
                if ready:
                    self._cloud = None
                stats, self._stats = list(self._stats), deque(maxlen=100)
                markers, self._markers = self._markers, None
                mesh, self._mesh = self._mesh, None
                cfg = dict(self.cfg)
            now = time.monotonic()
            try:
                if not self.sink.ready():
                    self._statics_sent = False
                    if cloud is not None:
                        with self._lock:
                            self.dropped += 1
                    self._last_markers = markers or self._last_markers  # for when a viewer comes
                    continue
                if not self._statics_sent:
                    self._send_statics(markers or self._last_markers)
                elif markers is not None:
                    self._log_markers(markers)
                for msg in stats:
                    self._log_stats(msg)
                if mesh is not None:
                    self._log_surface(*mesh)
                if cloud is not None:
                    next_log = now + 1.0 / cfg["max_rate"]
                    self._log_cloud(cloud, cfg)
                    with self._lock:
                        self.logged += 1
            except Exception as e:  # a bad message must not stop the bridge
                key = type(e).__name__ + str(e)[:80]
                if key not in self._warned:
                    self._warned.add(key)
                    log.error(f"could not log to Rerun: {e}")
            finally:
                self._watch(now, cloud is not None)
                if now >= next_report:
                    window = self._report(window, cfg)
                    next_report = now + cfg["report_period"]
                if cloud is None and self._cloud is not None:
                    self._stop.wait(max(0.0, min(next_log - time.monotonic(), 0.1)))

    def _watch(self, now: float, got_cloud: bool) -> None:
        """Say when clouds stop and when they come back."""
        log = self.get_logger()
        if got_cloud:
            if self._last_cloud_wall is None or self._silent:
                log.info(f"receiving clouds on {self.resolve_topic_name(self.cfg['topic'])}")
            self._last_cloud_wall, self._silent = now, False
        elif self._last_cloud_wall is not None and not self._silent and now - self._last_cloud_wall > STALE_S:
            log.warning(f"no cloud for {STALE_S:g} s on {self.resolve_topic_name(self.cfg['topic'])} "
                        f"(publisher stopped?); waiting, it resumes by itself")
            self._silent = True

    def _report(self, window: tuple, cfg: dict) -> tuple:
        wall0, r0, l0, d0 = window
        now = time.monotonic()
        with self._lock:
            r, lg, d = self.received, self.logged, self.dropped
        span = max(now - wall0, 1e-9)
        if r > r0 or d > d0:
            pct = 100.0 * (d - d0) / max(r - r0, 1)
            self.get_logger().info(f"clouds in the last {span:.1f} s: received {r - r0}, logged {lg - l0} "
                                   f"({(lg - l0) / span:.1f} Hz), dropped {d - d0} ({pct:.1f} %); "
                                   f"total dropped {d}")
        self._pub_dropped.publish(UInt64(data=d))
        if self._surface is not None:
            with self._lock:
                meshes, mesh_s = self.meshes, self._mesh_s
            self.get_logger().info(f"surface meshes: {meshes} in all, {1e3 * mesh_s / max(meshes, 1):.0f} ms "
                                   f"each on average")
        if self.sink.connected:
            self.sink.rec.log("stats/bridge/logged_hz", rr.Scalars((lg - l0) / span))
            self.sink.rec.log("stats/bridge/dropped", rr.Scalars(float(d)))
        return now, r, lg, d

    def _send_statics(self, markers: MarkerArray | None) -> None:
        """What a newly connected viewer needs first: z-up, the blueprint, the newest geometry."""
        rec = self.sink.rec
        rec.log("fountain", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        rec.send_blueprint(blueprint())
        if markers is not None:
            self._log_markers(markers)
        self._statics_sent = True

    def _log_markers(self, msg: MarkerArray) -> None:
        rec, paths = self.sink.rec, set()
        self._last_markers = msg
        for m in msg.markers:
            if m.action == Marker.DELETEALL:
                for path in self._geometry_paths:
                    rec.log(path, rr.Clear(recursive=False), static=True)
                self._geometry_paths = set()
                continue
            path = f"fountain/geometry/{m.ns or 'marker'}/{m.id}"
            if m.ns == PARTICLE_MARKER_NS:
                self._radius = 0.5 * m.scale.x
                continue
            if m.action == Marker.DELETE:
                rec.log(path, rr.Clear(recursive=False), static=True)
                self._geometry_paths.discard(path)
                continue
            shape = marker_archetype(m)
            if shape is None:
                self._warn_once(f"marker type {m.type}", f"{path}: marker type {m.type} is not drawn")
                continue
            rec.log(path, shape, static=True)
            paths.add(path)
        self._geometry_paths |= paths

    def _log_stats(self, msg: SimStats) -> None:
        rec = self.sink.rec
        self._step = int(msg.step)
        self._set_time(msg.header.stamp)
        for field, path in STATS_SERIES.items():
            rec.log(f"stats/{path}", rr.Scalars(float(getattr(msg, field))))
        for name, seconds in zip(msg.stage_names, msg.stage_times):
            rec.log(f"stats/timing/stage/{name}", rr.Scalars(float(seconds)))

    def _log_cloud(self, msg: PointCloud2, cfg: dict) -> None:
        points = pointcloud.decode(msg)
        t = self._set_time(msg.header.stamp)
        if self._last_stamp is not None:
            if t < self._last_stamp:
                self.get_logger().info(f"cloud time went back from {self._last_stamp:.3f} s to {t:.3f} s "
                                       f"(publisher restarted?); going on")
                self._range = None
            elif t > self._last_stamp:
                self._period = 0.8 * self._period + 0.2 * min(t - self._last_stamp, 1.0)
        self._last_stamp = t
        positions = pointcloud.xyz(points)
        names = points.dtype.names or ()
        field = cfg["color_by"]
        if field in names:
            colors = colors_of(points[field], *self._color_range(points[field], cfg["color_range"]))
        else:
            self._warn_once(f"field {field}", f"{cfg['topic']} has no field {field!r} to colour by "
                            f"(fields: {', '.join(names)}); drawing one colour")
            colors = COLORMAP_PACKED[len(COLORMAP) // 2 : len(COLORMAP) // 2 + 1]
        radius = cfg["point_radius"] or self._radius or FALLBACK_RADIUS_M
        rec = self.sink.rec
        rec.log("fountain/particles", rr.Points3D(positions, colors=colors, radii=[radius]))
        if self._surface is not None:
            with self._lock:  # newest only: a cloud the surface thread had no time for is replaced
                self._surface_job = (positions, msg.header.stamp)
                self._lock.notify_all()
        if cfg["trails"] and {"vx", "vy", "vz"} <= set(names) and len(points):
            velocities = np.stack([points["vx"], points["vy"], points["vz"]], axis=1)
            strips = trail_strips(positions, velocities, cfg["trails.count"], cfg["trails.length"], self._period,
                                  np.asarray(cfg["trails.gravity"]))
            rec.log("fountain/trails", rr.LineStrips3D(strips, radii=[0.5 * radius], colors=[(200, 230, 255, 160)]))
        elif not cfg["trails"] and self._trails_shown:
            rec.log("fountain/trails", rr.Clear(recursive=False))
        self._trails_shown = bool(cfg["trails"])

    def _log_surface(self, mesh, stamp) -> None:
        """The surface mesh at the time of the cloud it was made from; a Clear when that had no water."""
        rec = self.sink.rec
        self._set_time(stamp)
        if mesh is None:
            if self._surface_shown:
                rec.log("fountain/surface", rr.Clear(recursive=False))
            self._surface_shown = False
            return
        rec.log("fountain/surface", rr.Mesh3D(vertex_positions=mesh.vertices, triangle_indices=mesh.triangles,
                                              vertex_normals=mesh.normals, albedo_factor=WATER_RGBA))
        self._surface_shown = True

    # ------------------------------------------------------------------ surface thread
    def _run_surface(self) -> None:
        """Mesh the newest cloud, at most ``surface_rate`` times a second; the only caller of the
        surface's numba kernels. A failure is logged once per kind and the thread goes on."""
        keys = [s.key for s in self._surface.SURFACE_SETTINGS]
        t0 = time.monotonic()
        self._surface.load_kernels()
        self.get_logger().info(f"surface ready (kernels loaded in {time.monotonic() - t0:.1f} s)")
        next_mesh = time.monotonic()
        while not self._stop.is_set():
            self._stop.wait(max(0.0, next_mesh - time.monotonic()))
            with self._lock:
                self._lock.wait_for(lambda: self._stop.is_set() or self._surface_job is not None, timeout=0.5)
                job, self._surface_job = self._surface_job, None
                cfg, radius = dict(self.cfg), self._radius
            if job is None or self._stop.is_set():
                continue
            if radius is None:
                self._warn_once("surface radius", "no particle size on the geometry topic yet: the surface "
                                "waits for it (the spacing is 2 x the particle radius)")
                continue
            positions, stamp = job
            t0 = time.monotonic()
            next_mesh = t0 + 1.0 / cfg["surface_rate"]
            try:
                settings = self._surface.SurfaceSettings.from_values({k: cfg[k] for k in keys})
                mesh = self._surface.reconstruct_surface(positions, 2.0 * radius, settings)
            except Exception as e:  # e.g. a grid too large for the memory: say so, keep the points going
                self._warn_once("surface " + type(e).__name__ + str(e)[:80], f"no surface: {e}")
                continue
            with self._lock:
                self._mesh = (mesh, stamp)  # replaces one the logging thread has not taken yet
                self.meshes += 1
                self._mesh_s += time.monotonic() - t0
                self._lock.notify_all()

    def _color_range(self, values: np.ndarray, fixed: list[float]) -> tuple[float, float]:
        """The fixed range, or the 2nd..98th percentile of (a sample of) ``values``, smoothed over clouds."""
        if fixed[1] > fixed[0]:
            return fixed[0], fixed[1]
        if len(values) == 0:
            return (0.0, 1.0) if self._range is None else self._range
        lo, hi = percentile_range(values)
        if self._range is not None:
            lo, hi = 0.8 * self._range[0] + 0.2 * lo, 0.8 * self._range[1] + 0.2 * hi
        self._range = (lo, hi)
        return lo, hi

    def _set_time(self, stamp) -> float:
        t = stamp.sec + stamp.nanosec * 1e-9
        self.sink.rec.set_time("sim_time", duration=t)
        self.sink.rec.set_time("step", sequence=self._step)
        return t

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warning(text)

    def close(self) -> None:
        """Stop the logging thread, then flush and close the recording."""
        self._stop.set()
        with self._lock:
            self._lock.notify_all()
        self._thread.join(timeout=10.0)
        if self._surface_thread is not None:
            self._surface_thread.join(timeout=10.0)
        with self._lock:
            r, lg, d = self.received, self.logged, self.dropped
        meshes = f", surface meshes {self.meshes}" if self._surface is not None else ""
        self.get_logger().info(f"stopping: clouds received {r}, logged {lg}, dropped {d}{meshes}")
        self.sink.close()


def main(argv: list[str] | None = None) -> int:
    """Console script ``fountain_bridge [--ros-args ...]``. Exit 0 on Ctrl-C/SIGTERM, 2 for a bad parameter."""
    # Our own signal handling, so the context is still up while the recording is flushed and the
    # last report logged. SIGINT and SIGTERM only set a flag that the spin loop checks: an exception
    # raised from a handler could land inside rclpy's C++ calls (seen: a take_message turned into a
    # RuntimeError, exit 1 on Ctrl-C), so nothing is interrupted mid-call.
    rclpy.init(args=sys.argv if argv is None else argv, signal_handler_options=SignalHandlerOptions.NO)
    faulthandler.register(signal.SIGUSR1)  # `kill -USR1 PID` prints every thread's stack (diagnosis)
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda signum, frame: stop.set())  # also where the parent ignored SIGINT
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.set())
    try:
        node = BridgeNode()
    except SettingError as e:
        print(f"fountain_bridge: {e}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not stop.is_set():  # short waits, so a stop request is seen within 0.2 s
            executor.spin_once(timeout_sec=0.2)
    except ExternalShutdownException:
        pass
    finally:
        node.close()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
