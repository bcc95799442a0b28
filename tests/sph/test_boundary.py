"""Walls: lattice-shell sampling gives resting fluid its rest density, and the no-tunnelling guard."""
import numpy as np
import pytest

from fountain_sim.sph import Scene, Simulation
from fountain_sim.sph.boundary import collide, wall_surfaces

BOX = [{"type": "box", "min": [0, 0, 0], "max": [1, 1, 1], "open_top": True}]
BASIN = [{"type": "basin", "center": [0, 0, 0], "radius": 0.5, "height": 0.3},
         {"type": "nozzle", "position": [0, 0, 0.2], "radius": 0.05, "height": 0.2}]


def run_guard(items, pos, vel, dt=1e-3, pressure=0.0, gap=0.0):
    planes, cylinders = wall_surfaces(items)
    pos, vel = np.array(pos, float), np.array(vel, float)
    count = collide(pos, vel, len(pos), dt, planes, cylinders, np.full(len(pos), pressure), gap)
    return count, pos, vel


def test_resting_fluid_next_to_walls_edges_and_corners_has_rest_density():
    """Without gravity, a block filling the tank is at rho0 everywhere, corners included (to 0.1 %)."""
    sim = Simulation(Scene.load("hydrostatic_tank").with_overrides({"gravity": [0, 0, 0], "fluid.spacing": 0.03}))
    sim.update_neighbours()
    sim.compute_density()
    st = sim.state
    below_surface = st.positions[:, 2] < st.positions[:, 2].max() - 2 * sim.spacing
    assert np.allclose(st.density[below_surface], 1000.0, rtol=1e-3)


def test_guard_stops_crossings_of_box_faces_edges_and_corners():
    pos = [[-0.004, 0.5, 0.5], [0.5, 0.5, -0.002], [-0.004, 0.5, -0.001], [-0.001, -0.002, -0.003]]
    vel = [[-10, 0, 0], [0, 0, -5], [-10, 0, -3], [-3, -4, -5]]
    count, p, v = run_guard(BOX, pos, vel)
    assert count >= 4
    assert np.all(p >= 0.0) and np.all(p <= 1.0)
    assert v[0, 0] == 0 and v[1, 2] == 0


def test_guard_leaves_free_particles_and_the_open_top_alone():
    pos = [[0.5, 0.5, 0.5], [0.5, 0.5, 1.002]]
    vel = [[1, 1, 1], [0, 0, 5]]
    count, p, _ = run_guard(BOX, pos, vel)
    assert count == 0 and np.array_equal(p, pos)


@pytest.mark.parametrize("start,velocity,check", [
    ([0.3, 0.0, -0.001], [0, 0, -3], lambda p: p[2] >= 0.0),                       # basin floor
    ([0.501, 0.0, 0.1], [3, 0, 0], lambda p: np.hypot(p[0], p[1]) <= 0.5),          # basin wall, from inside
    ([0.499, 0.0, 0.1], [-3, 0, 0], lambda p: np.hypot(p[0], p[1]) >= 0.5),         # basin wall, from outside
    ([0.0, 0.02, 0.199], [0, 0, -3], lambda p: p[2] >= 0.2),                        # nozzle cap
    ([0.049, 0.0, 0.1], [-3, 0, 0], lambda p: np.hypot(p[0], p[1]) >= 0.05),        # nozzle side
])
def test_guard_on_basin_and_nozzle(start, velocity, check):
    count, p, _ = run_guard(BASIN, [start], [velocity])
    assert count == 1 and check(p[0])


@pytest.mark.parametrize("pressure,stop", [(0.0, 0.01), (100.0, 0.0)])
def test_guard_stops_a_particle_without_pressure_half_a_spacing_off(pressure, stop):
    """A spray particle (pressure 0: no wall force holds it) stops ``gap`` off the floor, where resting
    fluid's centres sit, whether it crosses that level or the floor itself in the step; a particle with
    pressure is left to the wall force down to the surface itself."""
    count, p, v = run_guard(BOX, [[0.5, 0.5, 0.005], [0.5, 0.5, -0.001]], [[0, 0, -10], [0, 0, -10]],
                            pressure=pressure, gap=0.01)
    assert count == (2 if pressure == 0.0 else 1)
    assert p[0, 2] == (0.01 if pressure == 0.0 else 0.005) and p[1, 2] == pytest.approx(stop, abs=2e-6)
    assert v[1, 2] == 0.0 and (v[0, 2] == 0.0) == (pressure == 0.0)


@pytest.mark.parametrize("solver", ["wcsph", "dfsph"])
@pytest.mark.parametrize("gap", [0.0, 0.5])
def test_a_dropped_particle_rests_fluid_wall_gap_spacings_off_the_floor(solver, gap):
    """``fluid.wall_gap`` reaches the guard for either solver: a lone particle (no pressure) dropped
    into the tank comes to rest that many spacings above the floor, and a live ``sim.set`` of it
    applies from the next step on."""
    sim = Simulation(Scene.from_dict({
        "name": "drop", "solver": solver, "effects": ["gravity"],
        "domain": {"min": [-0.05, -0.05, -0.05], "max": [0.35, 0.35, 0.5]},
        "fluid": {"spacing": 0.02, "wall_gap": gap}, "boundaries": [{"type": "box", "min": [0, 0, 0],
                                                                      "max": [0.3, 0.3, 0.45]}],
        "fluid_blocks": [{"type": "box", "min": [0.14, 0.14, 0.2], "max": [0.16, 0.16, 0.22]}]}))
    assert sim.pool.n == 1
    sim.advance(0.5)
    position = sim.pool.arrays["position"]
    assert position[0, 2] == pytest.approx(gap * sim.spacing, abs=1e-5)
    sim.set("fluid.wall_gap", 1.0)
    position[0, 2] = 0.1  # lift it: it falls again and stops at the new gap
    sim.advance(0.5)
    assert sim.pool.arrays["position"][0, 2] == pytest.approx(sim.spacing, abs=1e-5)
