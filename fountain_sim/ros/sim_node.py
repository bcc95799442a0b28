"""The ``fountain_sim`` node: runs a scene in real time and publishes it on ROS 2.

The node holds no physics; it translates between ROS and the engine (``fountain_sim.sph``).

Threads. The executor (multi-threaded) answers parameter and service calls. One simulation thread
owns the ``Simulation``: every numba kernel runs on it. It advances the simulation by
(wall time elapsed x ``real_time_factor``), at most ``MAX_LAG_S`` of wall time behind: when the
machine cannot keep up it steps as fast as it can and reports the achieved factor in
``/fountain/stats``. Parameter changes are validated at once (``Setting.validate``, the same check
``sim.set`` makes) so the reply is immediate, then queued; the simulation thread applies them
between steps. Loading a scene waits for the simulation thread to build it, in a callback group
of its own, so parameter calls are still answered meanwhile.

Topics (names in ``fountain_sim.ros``) and QoS. Every publisher is RELIABLE: a reliable writer
matches both reliable readers (RViz2's default) and best-effort ones (sensor-data QoS).
- ``/fountain/particles`` sensor_msgs/PointCloud2 at ``publish_rate`` when the state changed (once a
  second when it did not, e.g. paused, for late joiners), VOLATILE, KEEP_LAST 1 (only the newest
  cloud matters). Layout: ``pointcloud.FIELDS``, stamp = simulation time, frame ``frame_id``.
  Its readers listen on UDP loopback, not shared memory (``fountain_sim/config/fastdds.xml``, set by
  ``launch_scripts/env.sh``): through shared memory a SIGKILLed reader stalls the clouds to all others.
- ``/fountain/stats`` fountain_msgs/SimStats at ``stats_rate``, VOLATILE, KEEP_LAST 10.
- ``/clock`` rosgraph_msgs/Clock with each cloud period, when ``publish_clock``; VOLATILE, KEEP_LAST 1.
- ``/fountain/geometry`` visualization_msgs/MarkerArray, TRANSIENT_LOCAL, KEEP_LAST 1: published once
  per scene (a DELETEALL marker first), so late joiners asking for transient-local get it. Markers
  (``ns`` = item type, ``id`` = index in ``sim.geometry()``): ``domain`` and ``box`` as LINE_LIST
  edges, ``basin`` and ``nozzle`` as CYLINDER, and an invisible SPHERE in ns ``particle`` whose
  scale is the particle diameter.

Parameters: every engine setting of the loaded scene (``sim.settings()``) and the node's own
``NODE_SETTINGS``, each with the descriptor derived from its ``Setting`` (``params.descriptor``).
Reset-only settings are read-only. Loading another scene re-declares the engine parameters to that
scene's components and values.

Services: ``~/reset`` (std_srvs/Trigger; restarts the scene keeping the current live parameter
values), ``~/pause`` (std_srvs/SetBool; the same as setting ``paused``), ``~/load_scene``
(fountain_msgs/LoadScene; a broken scene is refused naming the key and the running one continues).
"""
from __future__ import annotations

import concurrent.futures
import math
import os
import queue
import sys
import threading
import time
import traceback
from typing import Any, Callable

import rclpy
from builtin_interfaces.msg import Time
from fountain_msgs.msg import SimStats
from fountain_msgs.srv import LoadScene
from geometry_msgs.msg import Point
from rcl_interfaces.msg import SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header
from std_srvs.srv import SetBool, Trigger
from visualization_msgs.msg import Marker, MarkerArray

from ..settings import Setting, SettingError, SettingGroup, suggestion
from . import (CLOCK_TOPIC, FIRST_CLOUD_LOG, GEOMETRY_TOPIC, PARTICLE_MARKER_NS, PARTICLES_TOPIC, SIM_NODE_NAME,
               STATS_TOPIC, params, pointcloud)

#: The cores numba may use (its NUMBA_NUM_THREADS, which defaults to the machine's).
_CORES = int(os.environ.get("NUMBA_NUM_THREADS", os.cpu_count() or 1))

#: The node's own settings; they become ROS parameters exactly as the engine's do.
NODE_SETTINGS = SettingGroup([
    Setting("scene", "str", "fountain", "scene to run: a built-in name or a path to a scene YAML file; "
            "setting it to another one loads that scene (as ~/load_scene does)"),
    Setting("seed", "int", 0, "random seed of the simulation (used when a scene loads or resets)",
            minimum=0, maximum=2 ** 31 - 1, live=False),
    Setting("paused", "bool", False, "hold the simulation (stats are still published; ~/pause sets it)"),
    Setting("real_time_factor", "float", 1.0, "simulated seconds wanted per wall second (the achieved "
            "factor is in /fountain/stats)", minimum=0.001, maximum=1000.0),
    Setting("publish_rate", "float", 30.0, "rate of /fountain/particles (and /clock)", unit="Hz",
            minimum=0.1, maximum=1000.0),
    Setting("stats_rate", "float", 5.0, "rate of /fountain/stats", unit="Hz", minimum=0.1, maximum=100.0),
    Setting("frame_id", "str", "fountain", "frame of the published cloud, stats and geometry"),
    Setting("publish_clock", "bool", True, "publish simulation time on /clock"),
    Setting("threads", "int", min(2, _CORES), "threads the numba kernels use at most (0: all cores). 2 is the "
            "default (1 on one core): on 2 cores, with the bridge on, 2 threads held a larger real-time factor "
            "than 1 in every fountain measured (docs/speed.md); more were not measured", minimum=0,
            maximum=_CORES),
])

def engine_settings(scene) -> SettingGroup:
    """The engine's parameters of a running scene: its solver (reset-only, so it can be chosen at launch:
    ``-p solver:=dfsph``) and every setting of its components (``Scene.settings``)."""
    from ..sph.scene import SOLVER_SETTING  # the engine loads with the first scene, not on importing this module

    return SettingGroup([SOLVER_SETTING, *scene.settings()])


#: The simulation never owes more than this much wall time of stepping: beyond it, it falls behind.
#: Within it, a node that can keep up catches up after a stall (a burst of work on the other processes, a
#: collection, a splash that takes more solver iterations), so simulated time keeps tracking wall time
#: (15 clouds at 30 Hz). At 0.1 s a node with 20 % to spare lost what each such stall put it behind
#: and held 0.92-0.97 x real time (docs/speed.md, twelfth session).
MAX_LAG_S = 0.5
#: What the description of a reset-only (read-only) parameter adds.
READ_ONLY_NOTE = "fixed when the scene loads (set it in the scene or a --params-file)"
#: Shortest sleep between batches of steps [s]: fewer wake-ups when a step is much shorter than this.
MIN_WAIT_S = 0.005
#: An unchanged state (paused) is published again this often, for subscribers that joined since [s].
REPUBLISH_S = 1.0
#: Longest a scene build may take before ~/load_scene gives up waiting (the first build compiles).
BUILD_TIMEOUT_S = 600.0

PARTICLES_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
STATS_QOS = QoSProfile(depth=10, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
CLOCK_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
GEOMETRY_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)


def stamp(seconds: float) -> Time:
    """builtin_interfaces/Time of a simulation time [s] >= 0."""
    sec = int(math.floor(seconds))
    return Time(sec=sec, nanosec=min(int(round((seconds - sec) * 1e9)), 999_999_999))


def geometry_markers(items: list[dict], frame_id: str, particle_radius: float) -> MarkerArray:
    """The scene geometry (``sim.geometry()``, SI, z-up) as markers; see the module docstring."""
    header = Header(frame_id=frame_id)
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    for index, item in enumerate(items):
        kind = item["type"]
        m = Marker(header=header, ns=kind, id=index, action=Marker.ADD)
        m.pose.orientation.w = 1.0
        if kind in ("domain", "box"):
            m.type = Marker.LINE_LIST
            m.scale.x = 0.005
            m.points = [Point(x=float(x), y=float(y), z=float(z)) for x, y, z in _box_edges(item["min"], item["max"])]
            rgba = (0.6, 0.6, 0.6, 0.8) if kind == "domain" else (0.8, 0.8, 0.7, 1.0)
        elif kind in ("basin", "nozzle"):
            m.type = Marker.CYLINDER
            r, h = float(item["radius"]), float(item["height"])
            if kind == "basin":  # center is the middle of the floor
                x, y, z = item["center"]
                m.pose.position.z = float(z) + 0.5 * h
            else:  # position is the centre of the column top
                x, y, z = item["position"]
                m.pose.position.z = float(z) - 0.5 * h
            m.pose.position.x, m.pose.position.y = float(x), float(y)
            m.scale.x = m.scale.y = 2.0 * r
            m.scale.z = h
            rgba = (0.7, 0.7, 0.75, 0.35) if kind == "basin" else (0.5, 0.5, 0.55, 1.0)
        else:
            continue  # e.g. boundary_particles: a count, nothing to draw
        m.color.r, m.color.g, m.color.b, m.color.a = rgba
        markers.append(m)
    size = Marker(header=header, ns=PARTICLE_MARKER_NS, id=0, action=Marker.ADD, type=Marker.SPHERE)
    size.pose.orientation.w = 1.0
    size.scale.x = size.scale.y = size.scale.z = 2.0 * float(particle_radius)
    markers.append(size)  # colour alpha 0: invisible in RViz2
    return MarkerArray(markers=markers)


def _box_edges(lo, hi) -> list[tuple]:
    """The 12 edges of an axis-aligned box as 24 end points (LINE_LIST order)."""
    corners = [(x, y, z) for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    points = []
    for i, a in enumerate(corners):
        for b in corners[i + 1:]:
            if sum(p != q for p, q in zip(a, b)) == 1:
                points += [a, b]
    return points


class SimNode(params.SettingParameters, Node):
    """See the module docstring. Raises ``SettingError`` at construction for a bad scene or parameter."""

    READ_ONLY_HINT = "its value now; a scene file or --params-file sets it when the scene loads"

    def __init__(self, **kwargs):
        super().__init__(SIM_NODE_NAME, **kwargs)
        from ..sph import Scene  # the engine (numba) loads here, not on importing this module

        self._Scene = Scene
        self._param_lock = threading.RLock()
        self._syncing = False
        self._commands: queue.Queue = queue.Queue()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self.exit_code = 0  # set by the simulation thread when the node must stop: 1 failed, 2 bad scene
        self._sim = None

        given = params.given_overrides(self)
        given.pop("use_sim_time", None)
        self._cfg = {s.key: params.from_ros(s, given.pop(s.key)) if s.key in given else s.default
                     for s in NODE_SETTINGS}
        scene = self._scene_with_overrides(Scene.load(self._cfg["scene"]), given)
        known = NODE_SETTINGS.keys() + engine_settings(scene).keys()
        for name in given:
            self.get_logger().warning(f"{name}: set in the parameters, but not a parameter of this node or of "
                                      f"scene {scene.name!r}{suggestion(name, known)}; ignored")
        self._scene = scene
        self._engine = SettingGroup([])
        for s in NODE_SETTINGS:
            self.declare_parameter(s.key, params.to_parameter(s, self._cfg[s.key]).value,
                                   params.descriptor(s, READ_ONLY_NOTE), ignore_override=True)
        self._sync_parameters(scene)
        self.add_on_set_parameters_callback(self._on_set)

        self._pub_cloud = self.create_publisher(pointcloud.PointCloud2, PARTICLES_TOPIC, PARTICLES_QOS)
        self._pub_stats = self.create_publisher(SimStats, STATS_TOPIC, STATS_QOS)
        self._pub_clock = self.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)
        self._pub_geometry = self.create_publisher(MarkerArray, GEOMETRY_TOPIC, GEOMETRY_QOS)
        slow = MutuallyExclusiveCallbackGroup()
        self.create_service(Trigger, "~/reset", self._on_reset, callback_group=slow)
        self.create_service(SetBool, "~/pause", self._on_pause, callback_group=slow)
        self.create_service(LoadScene, "~/load_scene", self._on_load_scene, callback_group=slow)
        self._thread = threading.Thread(target=self._run, name="simulation", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------------ parameters
    def _scene_with_overrides(self, scene, given: dict[str, Any]):
        """``scene`` with the given engine values (consumed from ``given``), validated as the scene is;
        a given ``solver`` first (``Scene.with_solver``: the old solver's own settings go, so that the
        fountain's WCSPH stiffness does not stop it running DFSPH), then the settings of that solver's scene."""
        if "solver" in given:
            scene = scene.with_solver(params.from_ros(engine_settings(scene).get("solver"), given.pop("solver")))
        group = scene.settings()
        values = {k: params.from_ros(group.get(k), given.pop(k)) for k in list(given) if k in group}
        return scene.with_overrides(values) if values else scene

    def parameter_setting(self, name: str) -> Setting | None:
        if name in NODE_SETTINGS:
            return NODE_SETTINGS.get(name)
        if name in self._engine:
            return self._engine.get(name)
        return None

    def set_parameters_atomically(self, parameter_list: list[Parameter]) -> SetParametersResult:
        with self._param_lock:  # one at a time, also against a scene load re-declaring the engine's
            return super().set_parameters_atomically(parameter_list)

    def _on_set(self, parameter_list: list[Parameter]) -> SetParametersResult:
        """Apply validated values: node settings now, a scene load waits for the build, engine settings queued."""
        if self._syncing:
            return SetParametersResult(successful=True)
        scene = [p for p in parameter_list if p.name == "scene" and p.value != self._cfg["scene"]]
        if scene:  # (the same value again changes nothing: ~/reset restarts, ~/load_scene reloads)
            ok, message = self._load(lambda: self._Scene.load(scene[0].value))
            if not ok:
                return SetParametersResult(successful=False, reason=message)
        engine = {}
        for p in parameter_list:
            if p.name == "frame_id" and p.value != self._cfg["frame_id"]:
                self._submit(self._publish_geometry)
            if p.name in NODE_SETTINGS:
                self._cfg[p.name] = p.value
            elif p.name in self._engine:
                engine[p.name] = p.value
        if engine:
            self._submit(lambda: self._apply(engine))
        self._wake.set()
        return SetParametersResult(successful=True)

    def _sync_parameters(self, scene) -> None:
        """Make the engine parameters those of ``scene``: declare new ones, drop gone ones, update values.

        Read-only parameters cannot be changed or undeclared through rclpy's public API, yet a scene load
        must replace them; this one place uses rclpy's internal setter for that."""
        group = engine_settings(scene)
        values = {"solver": scene.solver, **scene.values}
        with self._param_lock:
            self._syncing = True
            try:
                for key in self._engine.keys():
                    if key not in group:
                        self._parameters.pop(key, None)
                        self._descriptors.pop(key, None)
                self._engine = group
                changed, descriptors = [], {}
                for s in group:
                    p = params.to_parameter(s, values[s.key])
                    if not self.has_parameter(s.key):
                        self.declare_parameter(s.key, p.value, params.descriptor(s, READ_ONLY_NOTE),
                                               ignore_override=True)
                    elif self.get_parameter(s.key).value != p.value:
                        changed.append(p)
                        descriptors[s.key] = params.descriptor(s, READ_ONLY_NOTE)
                if changed:
                    self._set_parameters_atomically_common(changed, descriptors)
            finally:
                self._syncing = False

    def _live_values(self) -> dict[str, Any]:
        """Current values of the live engine parameters (what a reset keeps)."""
        with self._param_lock:
            return {s.key: params.from_ros(s, self.get_parameter(s.key).value) for s in self._engine if s.live}

    # ------------------------------------------------------------------ services
    def _on_reset(self, request, response):
        live = self._live_values()
        try:
            self._submit(lambda: self._reset(live)).result(timeout=BUILD_TIMEOUT_S)
            response.success, response.message = True, f"scene {self._scene.name!r} restarted at t = 0"
        except Exception as e:  # noqa: BLE001 - the reply carries it
            response.success, response.message = False, f"reset failed: {e}"
        return response

    def _on_pause(self, request, response):
        result = self.set_parameters([Parameter("paused", Parameter.Type.BOOL, bool(request.data))])[0]
        response.success = result.successful
        response.message = ("paused" if request.data else "running") if result.successful else result.reason
        return response

    def _on_load_scene(self, request, response):
        given = [(field, getattr(request, field)) for field in ("name", "path", "yaml") if getattr(request, field)]
        if len(given) != 1:
            response.success = False
            response.message = (f"load_scene: set exactly one of name, path, yaml (got "
                                f"{', '.join(f for f, _ in given) or 'none'})")
            return response
        field, text = given[0]
        Scene = self._Scene
        if field == "yaml":
            ok, message = self._load(lambda: Scene.from_yaml(text, source="load_scene yaml"))
        else:
            ok, message = self._load(lambda: Scene.load(text))
        if ok:
            with self._param_lock:
                self._syncing = True
                try:  # show what runs now, without loading it a second time
                    value = text if field != "yaml" else f"yaml:{self._scene.name}"
                    self._set_parameters_atomically_common([Parameter("scene", Parameter.Type.STRING, value)])
                finally:
                    self._syncing = False
                self._cfg["scene"] = value
        response.success, response.message = ok, message
        return response

    def _load(self, make_scene: Callable) -> tuple[bool, str]:
        """Validate a scene here, build it on the simulation thread; on any error the old one runs on."""
        try:
            scene = make_scene()
            self._submit(lambda: self._build(scene)).result(timeout=BUILD_TIMEOUT_S)
        except SettingError as e:
            return False, str(e)
        except concurrent.futures.TimeoutError:
            return False, f"scene: building took longer than {BUILD_TIMEOUT_S:g} s"
        except Exception as e:  # noqa: BLE001 - an engine failure on a scene that validated
            return False, f"scene: {type(e).__name__}: {e}"
        self._scene = scene
        self._sync_parameters(scene)
        return True, f"loaded scene {scene.name!r} ({len(scene.settings())} settings)"

    # ------------------------------------------------------------------ simulation thread
    def _submit(self, fn: Callable[[], Any]) -> concurrent.futures.Future:
        future: concurrent.futures.Future = concurrent.futures.Future()
        self._commands.put((fn, future))
        self._wake.set()
        return future

    def _drain(self) -> None:
        while True:
            try:
                fn, future = self._commands.get_nowait()
            except queue.Empty:
                return
            try:
                future.set_result(fn())
            except Exception as e:  # noqa: BLE001 - handed to whoever waits
                future.set_exception(e)

    def _build(self, scene) -> None:
        from ..sph import Simulation

        sim = Simulation(scene, seed=self._cfg["seed"])
        self._sim = sim
        self._restart_clock()
        self._publish_geometry()
        st = sim.stats()
        self.get_logger().info(f"scene {scene.name!r}: solver {st['solver']}, effects {st['effects']}, "
                               f"{st['alive']} particles at start, capacity {st['capacity']}")

    def _publish_geometry(self) -> None:
        sim = self._sim
        self._pub_geometry.publish(geometry_markers(sim.geometry(), self._cfg["frame_id"], sim.particle_radius))

    def _reset(self, live: dict[str, Any]) -> None:
        sim = self._sim
        sim.reset()
        for key, value in live.items():
            if sim.get(key) != value:
                sim.set(key, value)
        self._restart_clock()

    def _apply(self, values: dict[str, Any]) -> None:
        for key, value in values.items():
            if key in self._sim.settings():
                try:
                    self._sim.set(key, value)
                except SettingError as e:  # validated already; should the engine still refuse, say so
                    self.get_logger().error(f"engine refused {e}")
        self._version += 1

    def _restart_clock(self) -> None:
        now = time.monotonic()
        self._last_wall = now
        self._owed = 0.0
        self._version = getattr(self, "_version", 0) + 1
        self._rate_mark = (now, self._sim.time)
        self._restarted = now
        self._achieved = 0.0

    def _run(self) -> None:
        try:
            self._threads = None
            self._set_threads()
            self.get_logger().info(f"building scene {self._scene.name!r} (the first run compiles the numba "
                                   "kernels, which can take a minute)")
            try:
                self._build(self._scene)
            except SettingError as e:  # validated, yet the engine refused to build it (e.g. max_count)
                self.get_logger().error(f"cannot start scene {self._scene.name!r}: {e}")
                self.exit_code = 2
                return
            self._published, self._published_at = -1, 0.0
            self._next_cloud = self._next_stats = time.monotonic()
            self._first_cloud = True
            self._behind_log = 0.0
            self._guard_paused = False
            while not self._stop.is_set():
                self._wake.clear()
                self._drain()
                self._advance()
                self._publish()
                self._wait()
        except Exception:  # noqa: BLE001 - logged, and the node exits non-zero
            if self._stop.is_set() or not self.context.ok():
                return  # shutting down: publishers may already be gone
            self.get_logger().error("simulation thread failed:\n" + traceback.format_exc())
            self.exit_code = 1

    def _advance(self) -> None:
        """Step until the simulation has caught up with wall time x real_time_factor (or a cloud is due)."""
        now = time.monotonic()
        elapsed, self._last_wall = now - self._last_wall, now
        self._set_threads()
        if self._cfg["paused"]:
            self._owed = 0.0
            return
        rtf = self._cfg["real_time_factor"]
        self._owed = min(self._owed + elapsed * rtf, MAX_LAG_S * rtf)
        sim = self._sim
        while self._owed > 0.0 and self._commands.empty() and not self._stop.is_set():
            before = sim.time
            if sim.step() == 0.0:  # the engine's step guard paused it: say why once, stop stepping
                self._owed = 0.0
                if not self._guard_paused:
                    self._guard_paused = True
                    self.get_logger().error(f"simulation {sim.stats()['paused_reason']}; "
                                            "call ~/reset or ~/load_scene to go on")
                return
            self._guard_paused = False
            self._owed -= sim.time - before
            self._version += 1
            if time.monotonic() >= self._next_cloud:
                break

    def _set_threads(self) -> None:
        """numba's thread count is per calling thread: set it here, on the simulation thread."""
        if self._cfg["threads"] != self._threads:
            import numba

            self._threads = self._cfg["threads"]
            numba.set_num_threads(self._threads or numba.config.NUMBA_NUM_THREADS)

    def _publish(self) -> None:
        now = time.monotonic()
        sim, cfg = self._sim, self._cfg
        if now >= self._next_cloud:
            self._next_cloud = max(self._next_cloud + 1.0 / cfg["publish_rate"], now)
            header = Header(stamp=stamp(sim.time), frame_id=cfg["frame_id"])
            if self._version != self._published or now - self._published_at >= REPUBLISH_S:
                self._published_at = now
                s = sim.state
                self._pub_cloud.publish(pointcloud.encode(header, s["positions"], s["velocities"], s["density"],
                                                          s["pressure"], s["age"]))
                self._published = self._version
                if self._first_cloud:
                    self._first_cloud = False
                    self.get_logger().info(f"{FIRST_CLOUD_LOG}: {len(s['positions'])} particles on "
                                           f"{self.resolve_topic_name(PARTICLES_TOPIC)}")
            if cfg["publish_clock"]:
                self._pub_clock.publish(Clock(clock=header.stamp))
        if now >= self._next_stats:
            self._next_stats = max(self._next_stats + 1.0 / cfg["stats_rate"], now)
            self._publish_stats(now)

    def _publish_stats(self, now: float) -> None:
        sim, cfg = self._sim, self._cfg
        wall0, sim0 = self._rate_mark
        if now - wall0 > 0.0:
            self._achieved = max(sim.time - sim0, 0.0) / (now - wall0)
        self._rate_mark = (now, sim.time)
        st = sim.stats()
        msg = SimStats(header=Header(stamp=stamp(sim.time), frame_id=cfg["frame_id"]), step=st["step"],
                       dt=float(st["dt"]), step_wall_time=float(st["step_wall_s"]), particles_alive=st["alive"],
                       particles_emitted=st["emitted"], particles_recycled=st["recycled"],
                       particles_capacity=st["capacity"], density_error_mean=float(st["density_error_mean"]),
                       density_error_max=float(st["density_error_max"]),
                       kinetic_energy=float(st["kinetic_energy"]), max_speed=float(st["max_speed"]),
                       real_time_factor=float(self._achieved), solver=st["solver"],
                       solver_iterations=int(st["solver_iterations"]), effects=list(st["effects"]),
                       rollbacks=int(st["rollbacks"]), guard_paused=bool(st["paused"]),
                       paused_reason=st["paused_reason"] or "", clamp_count=int(st["clamp_count"]),
                       stage_names=list(st["stage_s"]), stage_times=[float(t) for t in st["stage_s"].values()])
        self._pub_stats.publish(msg)
        wanted = cfg["real_time_factor"]
        if not cfg["paused"] and self._achieved < 0.9 * wanted and now - self._behind_log > 10.0 \
                and now - self._restarted > 2.0:
            self._behind_log = now
            self.get_logger().warning(f"cannot keep up: running at {self._achieved:.3g}x real time "
                                      f"(real_time_factor {wanted:g}); stepping as fast as it can")

    def _wait(self) -> None:
        """Sleep until the next thing is due: a step owed, a cloud, stats, or a command (wakes at once)."""
        if not self._commands.empty():
            return
        if self._owed > 0.0 and not self._cfg["paused"]:
            return  # behind wall time (the batch stopped for a cloud): step on at once, never sleep
        due = min(self._next_cloud, self._next_stats)
        if not self._cfg["paused"]:  # steps come in batches of at least MIN_WAIT_S (not one wake per dt)
            owed_wall = max(-self._owed / self._cfg["real_time_factor"], MIN_WAIT_S)
            due = min(due, time.monotonic() + owed_wall)
        self._wake.wait(max(due - time.monotonic(), 0.0))

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=10.0)


def usage() -> str:
    lines = ["usage: fountain_sim [--ros-args [-p NAME:=VALUE] [--params-file FILE] [-r FROM:=TO] ...]", "",
             "Runs a scene in real time and publishes it (see `pydoc fountain_sim.ros.sim_node`).",
             "Node parameters (the scene's engine settings are parameters too: fountain_param list /fountain_sim):"]
    for s in NODE_SETTINGS:
        lines.append(f"  {s.key:<17} {s.description} (default {s.default!r}; {s.allowed()})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Console script ``fountain_sim [--ros-args ...]``. Exit 0 on a clean stop (Ctrl-C, SIGTERM),
    1 if the simulation failed, 2 for a bad scene or parameter."""
    argv = sys.argv if argv is None else argv
    own = argv[1:argv.index("--ros-args")] if "--ros-args" in argv else argv[1:]
    if own:  # everything goes after --ros-args; only -h/--help is the node's own
        print(usage(), file=sys.stdout if own[0] in ("-h", "--help") else sys.stderr)
        return 0 if own[0] in ("-h", "--help") else 2
    rclpy.init(args=argv)
    try:
        node = SimNode()
    except SettingError as e:
        print(f"fountain_sim: {e}", file=sys.stderr)
        rclpy.try_shutdown()
        return 2
    except Exception:
        if rclpy.ok():
            raise
        return 0  # stopped (SIGINT/SIGTERM) while starting up
    executor = MultiThreadedExecutor(num_threads=4)
    executor.add_node(node)
    try:
        while rclpy.ok() and not node.exit_code:
            executor.spin_once(timeout_sec=0.2)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # SIGINT/SIGTERM shut the context down between rclpy.ok() and spin_once's wait set (RCLError
        # "the given context is not valid", seen once in CI): a clean stop like any other
    finally:
        node.stop()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
    return node.exit_code


if __name__ == "__main__":
    sys.exit(main())
