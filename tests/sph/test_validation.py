"""Validation against known answers, at coarse resolutions (tolerances justified per test)."""
import math
from importlib import resources

import numpy as np
import pytest

from fountain_sim.sph import Scene, Simulation

G = 9.81


def test_hydrostatic_tank_pressure_is_rho_g_d_and_fluid_is_at_rest():
    """Tank 0.3 m deep at 0.03 m spacing (10 layers). After 1 s of settling (some 20 acoustic periods
    4H/c, damped by the scene's artificial viscosity) the pressure, averaged over the next 0.25 s
    to remove the residual ringing, follows rho0 g d: its slope within 5 %, and each layer deeper than
    three spacings within 10 % (nearer the surface the kernel reaches into the void and the clamped
    surface layer). At rest: rms speed below 1 % of sqrt(g H) = 1.7 m/s."""
    sim = Simulation(Scene.load("hydrostatic_tank").with_overrides({"fluid.spacing": 0.03}))
    sim.advance(1.0)
    depths, pressures, rms = [], [], []
    for _ in range(10):
        sim.advance(0.025)
        st = sim.state
        surface = st.positions[:, 2].max() + 0.5 * sim.spacing  # top of the top particle's cell
        depths.append(surface - st.positions[:, 2])
        pressures.append(st.pressure.copy())
        rms.append(math.sqrt(np.mean(np.sum(st.velocities ** 2, axis=1))))
    d, p = np.concatenate(depths), np.concatenate(pressures)
    deep = d > 2.5 * sim.spacing
    slope = np.polyfit(d[deep], p[deep], 1)[0]
    assert slope == pytest.approx(1000.0 * G, rel=0.05)
    for depth in (np.arange(3, 10) + 0.5) * sim.spacing:
        layer = np.abs(d - depth) < 0.5 * sim.spacing
        assert p[layer].mean() == pytest.approx(1000.0 * G * depth, rel=0.10)
    assert max(rms) < 0.01 * math.sqrt(G * 0.3)
    assert sim.stats()["clamp_count"] == 0


@pytest.mark.parametrize("speed", [3.0, 6.0])
def test_jet_particle_reaches_the_ballistic_apex(speed):
    """One isolated particle launched straight up at v peaks at v^2/(2g) above the nozzle. Symplectic
    Euler undershoots by about v dt / 2 (dt_max = 1 ms): tolerance v dt_max."""
    scene = Scene.load("jet").with_overrides({"emitter.speeds": [speed], "emitter.spread": 0.0,
                                              "emitter.jitter": 0.0, "emitter.generation_step": 10 ** 6})
    sim = Simulation(scene)
    z0 = sim.get("emitter.position")[2]
    apex = -np.inf
    while sim.time < 2 * speed / G:
        sim.step()
        apex = max(apex, float(sim.state.positions[:, 2].max()))
    assert sim.stats()["emitted"] == 1
    assert apex - z0 == pytest.approx(speed ** 2 / (2 * G), abs=speed * sim.get("time.dt_max"))


def martin_moyce():
    path = resources.files("fountain_sim") / "data" / "dam_break_martin_moyce.csv"
    return np.loadtxt(str(path), delimiter=",", comments="#", skiprows=4)


def test_dam_break_front_follows_martin_moyce():
    """Column a = 0.5 m wide, 2a high, at a/10 spacing (1000 particles). The front (leading particle
    plus half a spacing) is compared with Martin & Moyce (1952) up to T = 4.5. Their measured front
    lags the ideal-fluid one (the gate took time to lift, the floor had friction); free-slip SPH and
    potential-flow results run 10-20 % ahead of it, as here. Tolerance: every point from -5 % to
    +30 % of the measurement, rms relative deviation under 22 %."""
    sim = Simulation(Scene.load("dam_break"))
    a = 0.5
    ratios = []
    last = 0.0
    for T, Z in martin_moyce():
        if T > 4.5:
            break
        sim.advance(T * math.sqrt(a / (2 * G)) - sim.time)
        front = (sim.state.positions[:, 0].max() + 0.5 * sim.spacing) / a
        assert front >= last
        last = front
        ratios.append(front / Z)
    ratios = np.array(ratios)
    assert len(ratios) >= 6
    assert np.all(ratios > 0.95) and np.all(ratios < 1.30)
    assert math.sqrt(np.mean((ratios - 1.0) ** 2)) < 0.22
    assert sim.stats()["clamp_count"] == 0


def test_fountain_runs_clean_for_a_second():
    """The built-in fountain for 1 s: no particle leaves the domain (clamp count 0), the pool never
    leaks (emitted - recycled = alive - initial), density error stays small, nothing is non-finite."""
    sim = Simulation(Scene.load("fountain").with_overrides({"particles.lifetime": 0.5}))
    while sim.time < 1.0:
        sim.advance(0.1)
        s = sim.stats()
        assert s["alive"] == s["initial"] + s["emitted"] - s["recycled"] <= sim.get("particles.max_count")
        assert np.isfinite(sim.state.positions).all() and np.isfinite(sim.state.velocities).all()
    assert s["clamp_count"] == 0
    assert s["recycled"] > 0 and s["emitted"] > 200
    assert s["density_error_max"] < 0.05
    assert s["max_speed"] < 2 * max(sim.get("emitter.speeds"))
