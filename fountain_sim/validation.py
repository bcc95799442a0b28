"""Validation cases with known answers, as plain ROS-free code: scene construction, the error measures
and the reference answers with their sources. ``fountain_bench accuracy`` sweeps them, the tests use
them; nothing here times anything except the stepping itself.

Cases (each ``run(case, RunConfig)`` returns a ``Result`` with error measures and cost):

* ``hydrostatic``: water at rest in a tank; reference p = rho0 g (H - z) with H the fill height
  (Pascal's law; the wall test of Adami et al. 2012). Errors over the second half of the run:
  density error mean and max, and the pressure profile error RMS(p - rho0 g (H - z)) / (rho0 g H).
* ``dam_break``: a column a wide and 2a tall collapses; reference: the surge-front positions of
  Martin & Moyce (1952), Phil. Trans. R. Soc. A 244, in ``fountain_sim/data/dam_break_martin_moyce.csv``,
  non-dimensional T = t sqrt(2 g / a), Z = front / a. Error: RMS of Z(T) - Z_MM(T) over the data
  points the run covers.
* ``jet``: ballistic spray (no pressure); reference apex z0 + v^2 / (2 g) (energy conservation).
  Error: mean |apex - reference| / (v^2 / 2g) over particles that have passed their apex.
* ``fountain``: the report's two-storey fountain; references: mass balance
  initial + emitted - recycled = alive at every step (exactly), and each storey's apex
  z0 + v_k^2 / (2 g). Errors: the largest imbalance (particles) and the worst storey's
  |median apex - reference| / (v_k^2 / 2g) (pressure and viscosity in the jet make it non-zero).
"""
from __future__ import annotations

import csv
import math
import time
from dataclasses import asdict, dataclass, field
from importlib import resources

import numpy as np

from .sph import Scene, Simulation
from .sph.scene import CORE_SETTINGS, component_settings
from .sph.state import EMITTED

G = 9.81  # [m/s^2], the scenes' gravity
CASES = ("hydrostatic", "dam_break", "jet", "fountain")

#: hydrostatic tank: width and fill height H [m]; the built-in scene's
TANK_WIDTH, TANK_DEPTH = 0.3, 0.3
#: dam break: column width a [m] (height 2a, slab 0.1 m deep, channel 10 a long); Martin & Moyce's
#: results are non-dimensional, so a smaller column than the built-in one (a = 0.5 m) costs less
DAM_A = 0.25
DAM_SLAB = 0.1
DAM_T_END = 3.0  # non-dimensional end time T (the front is then near Z = 3.5)
#: dam break WCSPH sound speed: 10 x the largest flow speed sqrt(2 g 2a) (Monaghan 1994)
DAM_SOUND_SPEED = 10.0 * math.sqrt(2 * G * 2 * DAM_A)


#: the RunConfig fields a sweep varies one at a time around a case's defaults (spacing and cfl are swept
#: as series)
KNOBS = ("kernel", "stiffness", "wall_gap", "sweep", "step_speed", "pair_rows")


@dataclass
class RunConfig:
    """One point of a sweep. None keeps the case's default."""

    solver: str = "wcsph"
    spacing: float | None = None    # [m]
    cfl: float | None = None        # time-step factor, see ``scene_for``
    kernel: str | None = None       # cubic | wendland
    stiffness: float | None = None  # [Pa], WCSPH only
    duration: float | None = None   # simulated seconds (case default when None)
    wall_gap: float | None = None   # ``fluid.wall_gap``, in particle spacings
    sweep: str | None = None        # ``dfsph.sweep`` (auto | gauss_seidel | jacobi), DFSPH only
    step_speed: str | None = None   # ``time.step_speed`` (particle | closing)
    pair_rows: str | None = None    # ``dfsph.pair_rows`` (fixed16 | float32 | float64), DFSPH only

    def label(self) -> str:
        parts = [self.solver]
        for key in ("spacing", "cfl") + KNOBS:
            val = getattr(self, key)
            if val is not None:
                parts.append(f"{key}={val:g}" if isinstance(val, float) else f"{key}={val}")
        return " ".join(parts)


@dataclass
class Result:
    case: str
    config: RunConfig
    errors: dict[str, float]
    wall_s: float = 0.0          # seconds spent stepping
    simulated_s: float = 0.0
    steps: int = 0
    particle_steps: int = 0      # sum over steps of the particles alive
    solver_iterations: int = 0   # summed over steps (both DFSPH solves)
    particles: int = 0           # alive at the end
    extra: dict = field(default_factory=dict)

    @property
    def wall_per_sim_s(self) -> float:
        return self.wall_s / self.simulated_s if self.simulated_s else math.nan

    @property
    def ms_per_step(self) -> float:
        return 1e3 * self.wall_s / self.steps if self.steps else math.nan

    @property
    def particle_steps_per_s(self) -> float:
        return self.particle_steps / self.wall_s if self.wall_s else math.nan

    def row(self) -> dict:
        """Flat record for CSV and tables."""
        out = {"case": self.case, **{k: v for k, v in asdict(self.config).items() if k != "duration"}}
        out.update(self.errors)
        out.update(wall_s=self.wall_s, simulated_s=self.simulated_s, wall_per_sim_s=self.wall_per_sim_s,
                   ms_per_step=self.ms_per_step, particle_steps_per_s=self.particle_steps_per_s, steps=self.steps,
                   solver_iterations=self.solver_iterations, particles=self.particles)
        return out


# ---------------------------------------------------------------------------------- references
def martin_moyce() -> np.ndarray:
    """(K, 2) array of (T, Z) from Martin & Moyce (1952), Fig. 3 (n^2 = 2), as copied into the repo."""
    text = (resources.files("fountain_sim") / "data" / "dam_break_martin_moyce.csv").read_text()
    rows = [r for r in csv.reader(line for line in text.splitlines() if line and not line.startswith("#"))]
    return np.array([[float(t), float(z)] for t, z in rows[1:]])


def hydrostatic_pressure(z: np.ndarray, fill_height: float, rest_density: float = 1000.0, g: float = G):
    """p = rho0 g (H - z) [Pa] (Pascal's law), 0 above the surface."""
    return rest_density * g * np.maximum(fill_height - z, 0.0)


def ballistic_apex(z0: float, vz: float, g: float = G) -> float:
    """z0 + vz^2 / (2 g) [m]: the height where kinetic energy of the vertical motion is spent."""
    return z0 + vz * vz / (2.0 * g)


# ---------------------------------------------------------------------------------- error measures
def density_errors(density: np.ndarray, rest_density: float) -> tuple[float, float]:
    """(mean, max) of max(rho / rho0 - 1, 0): compression only, as ``sim.stats()`` reports it."""
    if density.size == 0:
        return 0.0, 0.0
    excess = np.maximum(density / rest_density - 1.0, 0.0)
    return float(excess.mean()), float(excess.max())


def pressure_profile_error(z: np.ndarray, p: np.ndarray, fill_height: float, rest_density: float = 1000.0):
    """RMS(p - rho0 g (H - z)) / (rho0 g H): 0 for the exact hydrostatic profile."""
    ref = hydrostatic_pressure(z, fill_height, rest_density)
    return float(np.sqrt(np.mean((p - ref) ** 2)) / (rest_density * G * fill_height))


def front_rms_error(times: np.ndarray, fronts: np.ndarray, a: float, g: float = G) -> tuple[float, int]:
    """RMS over the Martin & Moyce points inside the run of Z_sim(T) - Z_MM(T), Z = front / a,
    T = t sqrt(2 g / a); also how many points it used."""
    data = martin_moyce()
    T = np.asarray(times) * math.sqrt(2.0 * g / a)
    Z = np.asarray(fronts) / a
    inside = data[(data[:, 0] >= T[0]) & (data[:, 0] <= T[-1])]
    if inside.size == 0:
        return math.nan, 0
    diff = np.interp(inside[:, 0], T, Z) - inside[:, 1]
    return float(np.sqrt(np.mean(diff * diff))), int(inside.shape[0])


def convergence_order(spacings, errors) -> float:
    """Slope of log(error) against log(spacing) by least squares: error ~ spacing^order."""
    s, e = np.asarray(spacings, float), np.asarray(errors, float)
    ok = (s > 0) & (e > 0) & np.isfinite(e)
    if ok.sum() < 2:
        return math.nan
    return float(np.polyfit(np.log(s[ok]), np.log(e[ok]), 1)[0])


# ---------------------------------------------------------------------------------- scenes
#: the declared defaults of the time-step factor and the largest step
CFL = next(s.default for s in CORE_SETTINGS if s.key == "time.cfl")
DT_MAX = next(s.default for s in CORE_SETTINGS if s.key == "time.dt_max")


def _base(case: str) -> dict:
    """The case's scene as a mapping, from the built-in scene of the same physics."""
    if case == "hydrostatic":
        d = Scene.load("hydrostatic_tank").to_dict()
    elif case == "dam_break":
        a = DAM_A
        d = Scene.load("dam_break").to_dict()
        d["domain"] = {"min": [-0.1, -0.1, -0.1], "max": [10 * a + 0.1, DAM_SLAB + 0.1, 2.4 * a + 0.1]}
        d["boundaries"] = [{"type": "box", "min": [0.0, 0.0, 0.0], "max": [10 * a, DAM_SLAB, 2.4 * a],
                            "open_top": True}]
        d["fluid_blocks"] = [{"type": "box", "min": [0.0, 0.0, 0.0], "max": [a, DAM_SLAB, 2 * a]}]
        d["fluid"]["stiffness"] = 1000.0 * DAM_SOUND_SPEED ** 2 / 7.0
        d["fluid"]["spacing"] = a / 10
    elif case == "jet":
        d = Scene.load("jet").to_dict()
    elif case == "fountain":
        d = Scene.load("fountain").to_dict()
        d["particles"]["lifetime"] = 0.8  # so particles are recycled within the run
    else:
        raise ValueError(f"unknown case {case!r} (allowed: {', '.join(CASES)})")
    return d


def _sound_speed(d: dict) -> float:
    """WCSPH sound speed of a scene mapping, sqrt(7 B / rho0) (Tait)."""
    return math.sqrt(7.0 * d["fluid"].get("stiffness", 50000.0) / d["fluid"].get("rest_density", 1000.0))


def set_cfl(data: dict, cfl: float) -> None:
    """In a scene mapping, set ``time.cfl`` to ``cfl`` and scale ``time.dt_max`` by cfl / 0.4 (0.4 the
    default factor), so that the factor sets the step of a solver without a sound speed (DFSPH,
    ballistic) too: the time-step knob of the accuracy sweep and ``fountain_bench realtime --cfl``."""
    time_section = data.setdefault("time", {})
    time_section["cfl"] = float(cfl)
    time_section["dt_max"] = time_section.get("dt_max", DT_MAX) * float(cfl) / CFL


def scene_for(case: str, config: RunConfig | None = None) -> Scene:
    """The case's scene with the config's overrides, validated like any scene.

    spacing, kernel, wall_gap: ``fluid.spacing``, ``fluid.kernel``, ``fluid.wall_gap``. stiffness:
    ``fluid.stiffness`` (WCSPH). sweep, pair_rows: ``dfsph.sweep``, ``dfsph.pair_rows`` (DFSPH).
    step_speed: ``time.step_speed``.
    cfl: ``set_cfl`` (``time.cfl``, and ``time.dt_max`` scaled with it).
    solver 'dfsph' drops the WCSPH-only settings and replaces artificial viscosity (keyed to a sound
    speed DFSPH does not have) by the Laplacian viscosity it amounts to,
    nu = alpha c h / 10 with h = support / 2 (the continuum viscosity of Monaghan's term in 3D; Monaghan 2005,
    Rep. Prog. Phys. 68).
    """
    c = config or RunConfig()
    d = _base(case)
    fluid = d.setdefault("fluid", {})
    if c.spacing is not None:
        fluid["spacing"] = float(c.spacing)
    if c.kernel is not None:
        fluid["kernel"] = c.kernel
    if c.wall_gap is not None:
        fluid["wall_gap"] = float(c.wall_gap)
    if c.stiffness is not None:
        if c.solver != "wcsph":
            raise ValueError("stiffness applies to solver 'wcsph' only")
        fluid["stiffness"] = float(c.stiffness)
    if case != "jet":
        if c.solver not in ("wcsph", "dfsph"):
            raise ValueError(f"case {case!r}: solver must be wcsph or dfsph, got {c.solver!r}")
        if c.solver != d.get("solver"):
            _to_dfsph(d)
    elif c.solver != "none":
        raise ValueError("case 'jet' is ballistic: solver must be 'none'")
    for key in ("sweep", "pair_rows"):
        if getattr(c, key) is not None:
            if c.solver != "dfsph":
                raise ValueError(f"{key} applies to solver 'dfsph' only")
            d.setdefault("dfsph", {})[key] = getattr(c, key)
    if c.step_speed is not None:
        d.setdefault("time", {})["step_speed"] = c.step_speed
    spacing = fluid.get("spacing", 0.02)
    if c.cfl is not None:
        set_cfl(d, c.cfl)
    if case in ("hydrostatic", "dam_break"):
        # pool just big enough: the per-particle neighbour lists are allocated for the whole pool
        lo, hi = np.array(d["fluid_blocks"][0]["min"]), np.array(d["fluid_blocks"][0]["max"])
        d["particles"]["max_count"] = int(np.prod(np.floor((hi - lo) / spacing + 1e-9))) + 16
    return Scene.from_dict(d, source=case)


def _to_dfsph(d: dict) -> None:
    """Switch a WCSPH scene mapping to DFSPH (see ``scene_for``)."""
    c0 = _sound_speed(d)
    wcsph_only = {s.key for s in component_settings("wcsph", [], False)} - \
        {s.key for s in component_settings("dfsph", [], False)}
    for key in wcsph_only:
        section, sub = key.split(".", 1)
        d.get(section, {}).pop(sub, None)
    d["solver"] = "dfsph"
    effects = list(d.get("effects", []))
    if "artificial_viscosity" in effects:
        alpha = d.pop("artificial_viscosity", {}).get("alpha", 0.05)
        h = 0.5 * d["fluid"].get("spacing", 0.02) * d["fluid"].get("support_factor", 2.0)
        effects[effects.index("artificial_viscosity")] = "viscosity"
        d["fluid"]["viscosity"] = alpha * c0 * h / 10.0
    d["effects"] = effects


# ---------------------------------------------------------------------------------- running
def default_duration(case: str) -> float:
    """Simulated seconds of a case: long enough for its reference to be reached."""
    return {"hydrostatic": 0.5, "dam_break": DAM_T_END / math.sqrt(2 * G / DAM_A), "jet": 0.8,
            "fountain": 1.0}[case]


def step_or_fail(sim: Simulation) -> float:
    """``sim.step()``, raising where the step guard paused the run: a loop to a simulated time would
    otherwise wait for it forever (a paused step takes no time)."""
    dt = sim.step()
    if dt == 0.0 and sim.guard.paused_reason is not None:
        raise RuntimeError(f"{sim.scene.name}: {sim.guard.paused_reason}")
    return dt


class _Meter:
    """Steps a simulation, summing wall time, steps and particle-steps; solver iterations come from
    ``stats()['calls']`` (one 'pressure' launch per WCSPH step, one per DFSPH iteration of each solve)."""

    def __init__(self, sim: Simulation):
        self.sim = sim
        self.wall = self.steps = self.particle_steps = 0

    def step(self) -> None:
        n = self.sim.pool.n
        t0 = time.perf_counter()
        step_or_fail(self.sim)
        self.wall += time.perf_counter() - t0
        self.steps += 1
        self.particle_steps += n

    def until(self, t_end: float) -> None:
        """Advance to t_end (``sim.advance`` spreads the time left evenly over its steps); for cases
        without emission."""
        n = self.sim.pool.n
        t0 = time.perf_counter()
        steps = self.sim.advance(t_end - self.sim.time)
        self.wall += time.perf_counter() - t0
        self.steps += steps
        self.particle_steps += steps * n

    def result(self, case: str, config: RunConfig, errors: dict, **extra) -> Result:
        calls = self.sim.stats()["calls"]
        return Result(case, config, errors, wall_s=self.wall, simulated_s=self.sim.time, steps=self.steps,
                      particle_steps=self.particle_steps,
                      solver_iterations=int(calls.get("pressure", 0) + calls.get("divergence", 0)),
                      particles=self.sim.pool.n, extra=extra)


def run(case: str, config: RunConfig | None = None) -> Result:
    """Simulate one case with one configuration and measure its errors and cost."""
    config = config or RunConfig(solver="none" if case == "jet" else "wcsph")
    # one untimed step of a throwaway copy first: it compiles what this configuration's step needs (or
    # loads it from numba's cache), which the cost must not count. On a fresh checkout the float32 pair
    # rows' first run measured 34.8 s per simulated s against 1.29 for the 16-bit ones (eighteenth session)
    scene = scene_for(case, config)  # a Simulation only reads its scene (reset() goes back to it)
    Simulation(scene, seed=0).step()
    sim = Simulation(scene, seed=0)
    duration = config.duration if config.duration is not None else default_duration(case)
    return {"hydrostatic": _hydrostatic, "dam_break": _dam_break, "jet": _jet, "fountain": _fountain}[case](
        sim, config, duration)


def _hydrostatic(sim: Simulation, config: RunConfig, duration: float) -> Result:
    meter = _Meter(sim)
    rho0 = sim.values["fluid.rest_density"]
    samples = 10
    means, maxes, profiles = [], [], []
    for k in range(1, samples + 1):
        meter.until(duration * k / samples)
        if k > samples // 2:
            st = sim.state
            mean, mx = density_errors(st.density, rho0)
            means.append(mean)
            maxes.append(mx)
            profiles.append(pressure_profile_error(st.positions[:, 2], st.pressure, TANK_DEPTH, rho0))
    st = sim.state
    errors = {"density_error_mean": float(np.mean(means)), "density_error_max": float(np.max(maxes)),
              "pressure_profile_error": float(np.mean(profiles)),
              "max_speed": float(np.sqrt((st.velocities ** 2).sum(1)).max())}
    return meter.result("hydrostatic", config, errors)


def _dam_break(sim: Simulation, config: RunConfig, duration: float) -> Result:
    meter = _Meter(sim)
    rho0 = sim.values["fluid.rest_density"]
    half = 0.5 * sim.spacing
    times, fronts, means, maxes = [0.0], [float(sim.state.positions[:, 0].max()) + half], [], []
    samples = 40
    for k in range(1, samples + 1):
        meter.until(duration * k / samples)
        st = sim.state
        times.append(sim.time)
        fronts.append(float(st.positions[:, 0].max()) + half)
        mean, mx = density_errors(st.density, rho0)
        means.append(mean)
        maxes.append(mx)
    rms, used = front_rms_error(np.array(times), np.array(fronts), DAM_A)
    errors = {"front_rms_error": rms, "density_error_mean": float(np.mean(means)),
              "density_error_max": float(np.max(maxes))}
    return meter.result("dam_break", config, errors, times=times, fronts=fronts, points=used)


def _track_apex(sim: Simulation, apex: np.ndarray) -> np.ndarray:
    """Raise apex[id] to each alive particle's height (grows ``apex`` as ids appear)."""
    st = sim.state
    ids = st.id
    if ids.size and ids.max() >= apex.size:
        apex = np.concatenate([apex, np.full(int(ids.max()) + 1 - apex.size + 256, -np.inf)])
    np.maximum.at(apex, ids, st.positions[:, 2])
    return apex


def _jet(sim: Simulation, config: RunConfig, duration: float) -> Result:
    meter = _Meter(sim)
    v = sim.values
    vz = v["emitter.speeds"][0]
    z0 = v["emitter.position"][2]
    rise = vz * vz / (2 * G)
    apex = np.full(0, -np.inf)
    while duration - sim.time > 1e-12:
        meter.step()
        apex = _track_apex(sim, apex)
    st = sim.state
    done = st.id[st.age > vz / G + 0.05]  # past the apex
    err = float(np.mean(np.abs(apex[done] - ballistic_apex(z0, vz)))) / rise if done.size else math.nan
    return meter.result("jet", config, {"apex_error": err}, apex_particles=int(done.size))


def _fountain(sim: Simulation, config: RunConfig, duration: float) -> Result:
    meter = _Meter(sim)
    v = sim.values
    speeds = sorted(v["emitter.speeds"])
    z0 = v["emitter.position"][2]
    refs = [ballistic_apex(z0, s) for s in speeds]
    apex = np.full(0, -np.inf)
    passed = np.zeros(0, dtype=bool)
    imbalance = 0
    while duration - sim.time > 1e-12:
        meter.step()
        apex = _track_apex(sim, apex)
        s = sim.stats()
        imbalance = max(imbalance, abs(s["initial"] + s["emitted"] - s["recycled"] - s["alive"]))
        st = sim.state
        if passed.size < apex.size:
            passed = np.concatenate([passed, np.zeros(apex.size - passed.size, dtype=bool)])
        emitted = st.id[(sim.pool.arrays["kind"][: sim.pool.n] == EMITTED) & (st.age > speeds[-1] / G + 0.05)]
        passed[emitted] = True
    heights = apex[passed[: apex.size]]
    errors = {"mass_balance_error": float(imbalance)}
    edges = [-np.inf] + [0.5 * (a + b) for a, b in zip(refs[:-1], refs[1:])] + [np.inf]
    storey_errors = []
    for k, (ref, speed) in enumerate(zip(refs, speeds)):
        group = heights[(heights > edges[k]) & (heights <= edges[k + 1])]
        med = float(np.median(group)) if group.size else math.nan
        errors[f"apex_{speed:g}"] = med
        storey_errors.append(abs(med - ref) / (speed * speed / (2 * G)))
    errors["apex_error"] = float(np.max(storey_errors))  # nan when a storey has no particle past its apex yet
    return meter.result("fountain", config, errors, apex_reference=refs)
