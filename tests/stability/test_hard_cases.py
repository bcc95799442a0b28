"""Issue 6's hard cases, each checked against the invariants (fountain_sim.sph.invariants) after every
step, with every registered pressure solver. Coarse resolutions (0.05 m spacing, a few hundred
particles) and a few tenths of a second: long enough for an explosion to show, short enough for CI.

Tolerances, stated once: energy may exceed its budget by ENERGY_REL_TOL of it (symplectic Euler's
O(dt) error); the density error bound is per case, because an impact at 30 m/s compresses a fluid
whose speed of sound is 20 m/s far more than water at rest is compressed.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from stability_cases import PRESSURE_SOLVERS, make, rows_by_id, run
from fountain_sim.sph.invariants import Invariants, refresh_density

ENERGY_REL_TOL = 0.02
SPACING = 0.05
#: density error of fluid at rest or gently moving (WCSPH is tuned for ~1 %)
CALM_DENSITY = 0.05
#: density error of a fountain: jets land in the basin at 7 m/s and particles leave the nozzle half a
#: spacing apart
FOUNTAIN_DENSITY = 0.2


def fountain(solver, **overrides):
    return make("fountain", solver, **{"fluid.spacing": SPACING, **overrides})


def tank(solver, **overrides):
    return make("hydrostatic_tank", solver, **{"fluid.spacing": SPACING, **overrides})


def closed_tank(solver, **overrides):
    """The hydrostatic tank with a lid (for gravity pointing up)."""
    return tank(solver, boundaries=[{"type": "box", "min": [0.0, 0.0, 0.0], "max": [0.3, 0.3, 0.45],
                                     "open_top": False}], **overrides)


def checked(sim, density_bound=CALM_DENSITY, **kw) -> Invariants:
    return Invariants(sim, density_bound=density_bound, rel_tol=ENERGY_REL_TOL, **kw)


# ------------------------------------------------------------------------------ 1. coincident emission
def burst(solver, clearance):
    """200 particles due at one point in the first step: speed 0, no spread, pool room for exactly 200."""
    sim = fountain(solver, **{"emitter.speeds": [0.0], "emitter.spread": 0.0, "emitter.jitter": 0.0,
                              "emitter.rate": 1e6, "emitter.clearance": clearance,
                              "emitter.position": [0.15, 0.15, 0.6]})
    sim.set("particles.max_count", sim.stats()["alive"] + 200)
    return sim


def test_coincident_emission_is_spaced_by_the_emitter(solver):
    """The report's fireworks: with the no-overlap rule on (the default clearance), the 200 particles due
    at one point do not all appear: each waits until the one before has fallen clear."""
    sim = burst(solver, clearance=0.5)
    inv = checked(sim)
    sim.step()
    inv.check()
    assert sim.stats()["emitted"] == 1
    run(sim, 0.3, inv)
    emitted = sim.stats()["emitted"]
    assert 2 <= emitted <= 10, emitted  # falling half a spacing from rest takes 0.07 s
    assert sim.stats()["rollbacks"] == 0


def test_coincident_emission_without_clearance_pauses_cleanly(solver):
    """With the no-overlap rule off, particles pile up at one point. The guard rolls back and retries
    at smaller steps (each emitting fewer), and when that cannot help it pauses, saying why; what it
    publishes stays finite and in the domain, and further steps change nothing."""
    sim = burst(solver, clearance=0.0)
    for _ in range(200):
        if sim.step() == 0.0:
            break
    stats = sim.stats()
    assert stats["paused"], "200 coincident particles did not trouble the solver at all"
    assert "density error" in stats["paused_reason"] or "speed" in stats["paused_reason"]
    assert stats["rollbacks"] >= 1
    pos = sim.state.positions.copy()
    assert np.isfinite(pos).all() and np.isfinite(sim.state.velocities).all()
    assert ((pos >= sim.lo) & (pos <= sim.hi)).all()
    t = sim.time
    assert sim.step() == 0.0 and sim.advance(0.01) == 0
    assert sim.time == t and np.array_equal(sim.state.positions, pos)


# ------------------------------------------------------------------------------ 2. fast jet
@pytest.mark.parametrize("step_speed", ["particle", "closing"])
def test_30_m_s_jet_into_a_shallow_basin(solver, step_speed):
    """A 30 m/s jet falls back into a basin 5 cm deep at 30 m/s: 1.5 x the fluid's speed of sound.
    Gravity is 30 g so that it falls back within 0.2 s of flight (at 1 g it would need a 46 m drop).
    Splashes may fly over the rim and off the 3 m wide scene (the clamp takes them at its side faces),
    but nothing tunnels: nothing gets below the floor and basin floor (z = 0) or into the nozzle."""
    sim = fountain(solver, **{"emitter.speeds": [30.0], "emitter.spread": 0.5, "gravity": [0.0, 0.0, -300.0],
                              "fluid_blocks": [{"type": "basin", "depth": 0.05}], "domain.max": [1.5, 1.5, 2.0],
                              "time.step_speed": step_speed})
    inv = checked(sim, density_bound=1.0, clamp=False)
    nozzle = next(b for b in sim.scene.boundaries if b["type"] == "nozzle")
    top, radius = nozzle["position"][2], nozzle["radius"]
    end = sim.time + 0.5
    while sim.time < end:
        assert sim.step() > 0.0, sim.stats()["paused_reason"]
        inv.check()
        pos = sim.state.positions
        assert pos[:, 2].min() >= -1e-6, f"t={sim.time:.4f} s: a particle below the floor at {pos[:, 2].min():.4g} m"
        inside = (np.hypot(pos[:, 0], pos[:, 1]) < radius - 1e-6) & (pos[:, 2] < top - 1e-6)
        assert not inside.any(), f"t={sim.time:.4f} s: a particle inside the nozzle column"
    stats = sim.stats()
    assert stats["emitted"] > 100
    assert stats["wall_collisions"] > 0  # it did hit the walls
    assert stats["max_speed"] < 40.0


# ------------------------------------------------------------------------------ 3. stiff fluid, huge steps
def unseen_approach(d: np.ndarray, w: np.ndarray, d_min: float) -> np.ndarray:
    """For pairs at offsets d moving apart at w (rows), the time [s] at which each would come within d_min
    on its straight path (inf where it never does)."""
    dw = np.einsum("ij,ij->i", d, w)
    ww = np.einsum("ij,ij->i", w, w)
    disc = dw * dw - ww * (np.einsum("ij,ij->i", d, d) - d_min * d_min)
    hits = (dw < 0.0) & (disc > 0.0)
    out = np.full(len(d), np.inf)
    out[hits] = (-dw[hits] - np.sqrt(disc[hits])) / ww[hits]
    return out


def controller_bound(sim) -> float:
    """The CFL bound of the next step [s], from the state before it: cfl spacings at c + the fastest
    particle that has a neighbour, and (support_factor - 1 - cfl) spacings (at least cfl; ``lone``) at the
    fastest that has none (``Simulation.choose_dt``), counted on the neighbours the step will find; with
    ``time.step_speed: closing``, cfl spacings at c + the fastest closing speed of a fluid or wall pair,
    and for the pairs that are not yet neighbours, found here by a k-d tree: none within 2 h comes within
    d_min = h - lone on its straight path, and (2 h - d_min) / 2 at the fastest particle's speed."""
    from scipy.spatial import cKDTree

    refresh_density(sim)  # the neighbours of these positions, as the step finds them again
    c, cfl, s = sim.solver.sound_speed(), sim.get("time.cfl"), sim.spacing
    n, nl = sim.pool.n, sim.neighbours
    speed = np.linalg.norm(sim.state.velocities, axis=1)
    free = (nl.count[:n] == 0) & (nl.wall_count[:n] == 0)
    vmax = float(speed[~free].max()) if (~free).any() else 0.0
    vfree = float(speed[free].max()) if free.any() else 0.0
    lone = max(sim.get("fluid.support_factor") - 1 - cfl, cfl) * s
    unseen = math.inf
    if sim.get("time.step_speed") == "closing":  # the fastest pair closing in, and the pairs not yet neighbours
        x, v = sim.pool.arrays["position"][:n], sim.pool.arrays["velocity"][:n]
        vmax = 0.0
        for rows, counts, xj, vj in ((nl.nbr, nl.count[:n], x, v), (nl.wall_nbr, nl.wall_count[:n],
                                                                     sim.walls.position, None)):
            i = np.repeat(np.arange(n), counts)
            j = rows[:n][np.arange(rows.shape[1])[None, :] < counts[:, None]]
            d = x[i] - xj[j]
            dot = np.einsum("ij,ij->i", v[i] - (0.0 if vj is None else v[j]), d)
            close = -dot / np.linalg.norm(d, axis=1)
            vmax = max(vmax, float(close.max()) if close.size else 0.0)
        h = sim.support
        d_min = max(h - lone, 0.0)
        if speed.max() > 0.0:
            unseen = (2.0 * h - d_min) / (2.0 * float(speed.max()))
        tree = cKDTree(x)
        pairs = tree.query_pairs(2.0 * h, output_type="ndarray")
        walls = tree.sparse_distance_matrix(cKDTree(sim.walls.position), 2.0 * h, output_type="ndarray")
        for d, w in ((x[pairs[:, 0]] - x[pairs[:, 1]], v[pairs[:, 0]] - v[pairs[:, 1]]),
                     (x[walls["i"]] - sim.walls.position[walls["j"]], v[walls["i"]])):
            far = np.linalg.norm(d, axis=1) >= h
            if far.any():
                unseen = min(unseen, float(unseen_approach(d[far], w[far], d_min).min()))
        vfree = 0.0
    bound = cfl * s / (c + vmax) if c + vmax > 0 else math.inf
    if vfree > 0:
        bound = min(bound, lone / vfree)
    return min(bound, unseen)


@pytest.mark.parametrize("solver", ["wcsph"])  # stiffness is WCSPH's; DFSPH is incompressible
@pytest.mark.parametrize("clearance", [0.5, 1.0])
def test_stiff_fluid_at_the_controllers_step(solver, clearance):
    """Stiffness x 100 (speed of sound 10x): the controller shrinks dt 10x and the fountain runs clean.
    (At the default clearance this broke the energy budget by 12 J within 5 steps at t = 0.11 s before the
    emitter checked density: it had put a particle where it compressed a clump of the jet.)"""
    sim = fountain(solver)
    sim = fountain(solver, **{"fluid.stiffness": 100.0 * sim.get("fluid.stiffness"), "emitter.clearance": clearance})
    inv = checked(sim, density_bound=FOUNTAIN_DENSITY)
    for _ in range(1500):
        bound = controller_bound(sim)
        dt = sim.step()
        assert 0.0 < dt <= bound * (1 + 1e-9)
        inv.check()
    assert sim.stats()["rollbacks"] == 0


def test_emission_never_compresses_the_fluid(solver):
    """The emitter's no-overlap rule: a particle is placed only where it leaves its own density and its
    neighbours' at or below rest density, so a placement stores no elastic energy. The fast storey
    passes through the slow one (pressure is clamped at 0), so the jet carries clumps just under rest
    density; with stiffness x 100 a particle placed half a spacing from one stored up to 159 J (nozzle at
    0.4 m). Neighbours are checked against their density of the step's start: 1 % slack for that."""
    sim = fountain(solver, **{"emitter.position": [0.0, 0.0, 0.4]})
    if solver == "wcsph":
        sim = fountain(solver, **{"fluid.stiffness": 100.0 * sim.get("fluid.stiffness"),
                                  "emitter.position": [0.0, 0.0, 0.4]})
    rho0, h = sim.get("fluid.rest_density"), sim.support
    fresh_seen = 0
    while sim.time < 0.2:
        assert sim.step() > 0.0
        refresh_density(sim)
        st = sim.state
        for i in np.nonzero(st.age == 0.0)[0]:
            fresh_seen += 1
            assert st.density[i] <= rho0 * (1 + 1e-9), f"t={sim.time:.4f} s: placed at {st.density[i]:.1f} kg/m^3"
            near = np.linalg.norm(st.positions - st.positions[i], axis=1) < h
            assert st.density[near].max() <= 1.01 * rho0, f"t={sim.time:.4f} s: a neighbour compressed"
    assert fresh_seen > 20


def test_the_fountain_at_cfl_0_8_runs_clean(solver):
    """Longer steps, CFL 0.8 with dt_max scaled with it (as ``fountain_bench realtime --cfl 0.8`` and the
    accuracy sweep run them), with closing speeds: the fountain keeps every invariant for a second, the
    domain clamp's included, without a rollback. At CFL 1.0 a WCSPH jet particle is kicked to the
    domain's top at 3 m (the fast storey's apex is 2.83 m) within 0.9 s."""
    sim = fountain(solver, **{"time.cfl": 0.8, "time.dt_max": 0.004, "time.step_speed": "closing"})
    run(sim, 1.0, checked(sim, density_bound=FOUNTAIN_DENSITY))
    assert sim.stats()["rollbacks"] == 0


def test_the_dfsph_fountain_at_cfl_0_8_with_the_particle_speed_runs_clean():
    """The README's DFSPH fountain at CFL 0.8 with the particle speed (where closing speeds would not
    lengthen its step: the jets' own speed bounds it): every invariant for a second, no rollback. (WCSPH
    so sends a splash to the scene's side, 1.5 m out, at 0.98 s: the domain clamp's invariant.)"""
    sim = fountain("dfsph", **{"time.cfl": 0.8, "time.dt_max": 0.004})
    run(sim, 1.0, checked(sim, density_bound=FOUNTAIN_DENSITY))
    assert sim.stats()["rollbacks"] == 0


@pytest.mark.parametrize("step_speed", ["particle", "closing"])
def test_a_step_ten_times_too_large_is_capped(solver, step_speed):
    """dt_max 10x the step the controller takes in the running fountain: the steps stay within its
    CFL bound and the fountain runs clean, with either speed the CFL condition takes. DFSPH chooses its
    step after the divergence solve (SPlisHSPlasH's order), so its bound is from the velocities that
    solve leaves."""
    sim = fountain(solver, **{"time.step_speed": step_speed})
    inv = checked(sim, density_bound=FOUNTAIN_DENSITY)
    run(sim, 0.1, inv)
    sim.set("time.dt_max", min(10.0 * sim.stats()["dt"], sim.settings().get("time.dt_max").maximum))
    bounds = []
    if solver == "dfsph":
        solve = sim.solver._solve

        def observed(vel, dt, divergence, *rest):
            result = solve(vel, dt, divergence, *rest)
            if divergence:
                bounds.append(controller_bound(sim))
            return result
        sim.solver._solve = observed
    for _ in range(500):
        bounds.append(controller_bound(sim))
        dt = sim.step()
        assert dt <= bounds[-1] * (1 + 1e-9)
        inv.check()
    assert sim.stats()["rollbacks"] == 0


# ------------------------------------------------------------------------------ 4. overlapping start
def test_block_at_half_the_rest_spacing_pauses_before_publishing_anything(solver):
    """A block squeezed to half the rest spacing is at 8x the rest density: its pressure (Tait:
    8^7 B; DFSPH: the whole compression removed in one step) would blow it apart at hundreds of m/s.
    The guard tries smaller steps, then pauses on the first step, naming the density error or the
    speed; the state stays exactly as given."""
    sim = tank(solver)
    pos = sim.state.positions
    pos[:] = pos.min(0) + 0.5 * (pos - pos.min(0))
    given = sim.state.positions[rows_by_id(sim)].copy()
    assert sim.step() == 0.0
    stats = sim.stats()
    assert stats["paused"], "a block at 8x the rest density did not trouble the solver"
    assert "density error" in stats["paused_reason"] or "speed" in stats["paused_reason"], stats["paused_reason"]
    assert stats["rollbacks"] == sim.guard.max_retries + 1
    assert stats["time"] == 0.0 and stats["step"] == 0
    # a loop to a simulated time (the benchmarks' and the validation runs') stops with the reason
    from fountain_sim.validation import step_or_fail
    with pytest.raises(RuntimeError, match="density error|speed"):
        step_or_fail(sim)
    assert np.array_equal(sim.state.positions[rows_by_id(sim)], given)
    assert np.isfinite(sim.state.velocities).all() and not sim.state.velocities.any()


# ------------------------------------------------------------------------------ 5. live jumps
def jump_run(sim, inv, key, value, before=0.2, after=0.3):
    run(sim, before, inv)
    old = sim.get(key)
    sim.set(key, value)
    inv.changed(key, old)
    run(sim, after, inv)


def test_gravity_times_ten_and_reversed(solver):
    """The water falls 15 cm up onto the lid at 10 g."""
    sim = closed_tank(solver)
    inv = checked(sim, density_bound=0.5)  # it hits the lid at 5 m/s: Mach 0.2 for WCSPH
    jump_run(sim, inv, "gravity", [0.0, 0.0, 98.1])
    z = sim.state.positions[:, 2]
    assert z.mean() > 0.25  # it went up
    assert sim.stats()["rollbacks"] == 0


def test_emitter_rate_times_100(solver):
    sim = fountain(solver)
    inv = checked(sim, density_bound=0.3)
    jump_run(sim, inv, "emitter.rate", 100.0 * sim.get("emitter.rate"))


def test_max_count_cut_to_a_tenth_of_the_alive(solver):
    sim = fountain(solver)
    inv = checked(sim, density_bound=0.3)
    run(sim, 0.2, inv)
    cut = max(sim.stats()["alive"] // 10, 1)
    jump_run(sim, inv, "particles.max_count", cut, before=0.0)
    assert sim.stats()["alive"] <= cut


@pytest.mark.parametrize("solver", ["wcsph"])  # stiffness is WCSPH's; DFSPH is incompressible
def test_stiffness_times_a_hundredth(solver):
    """Speed of sound 2 m/s under a 7 m/s jet: a soft, strongly compressed fluid, but no blow-up."""
    sim = fountain(solver)
    inv = checked(sim, density_bound=1.0)
    jump_run(sim, inv, "fluid.stiffness", 0.01 * sim.get("fluid.stiffness"))


@pytest.mark.parametrize("viscosity", ["minimum", "maximum"])
def test_viscosity_at_the_ends_of_its_range(solver, viscosity):
    sim = fountain(solver)
    setting = sim.settings().get("fluid.viscosity")
    inv = checked(sim, density_bound=0.3)
    jump_run(sim, inv, "fluid.viscosity", setting.minimum if viscosity == "minimum" else setting.maximum)
    assert sim.stats()["rollbacks"] == 0


def test_dt_max_cut_to_a_256th(solver):
    """The step drops from the controller's 2 ms to 8 us at once. DFSPH removes the compression left no
    faster than its reference step allows, and that reference follows the drop over the time that
    elapses: with one step's memory the second short step removed it all, +124 J on 97 J."""
    sim = fountain(solver)
    inv = checked(sim, density_bound=0.3)
    jump_run(sim, inv, "time.dt_max", sim.get("time.dt_max") / 256.0, after=0.02)
    assert sim.stats()["rollbacks"] == 0


# ------------------------------------------------------------------------------ 6. long hydrostatic tank
FREE_FALL = math.sqrt(2 * 9.81 * 0.3)  # [m/s] the speed scale of water 0.3 m deep
_tanks: dict[str, dict] = {}


def tank_20_s(solver) -> dict:
    """20 s of the tank (run once per solver, shared by the two tests below): the invariants after every
    step, and the largest speed after the first second and over the last 5 s."""
    if solver not in _tanks:
        sim = tank(solver)
        inv = Invariants(sim, density_bound=CALM_DENSITY, rel_tol=0.01)
        out = {"failure": None, "fastest": 0.0, "fastest_at": 0.0, "late": 0.0}
        try:
            while sim.time < 20.0:
                assert sim.step() > 0.0, sim.stats()["paused_reason"]
                inv.check()
                vmax = sim.stats()["max_speed"]
                if sim.time > 1.0 and vmax > out["fastest"]:
                    out["fastest"], out["fastest_at"] = vmax, sim.time
                if sim.time > 15.0:
                    out["late"] = max(out["late"], vmax)
        except AssertionError as e:
            out["failure"] = str(e)
        out["drift"] = inv.total_energy() / inv.initial_energy - 1.0
        _tanks[solver] = out
    return _tanks[solver]


@pytest.mark.parametrize("solver", PRESSURE_SOLVERS)
def test_hydrostatic_tank_20_s_energy_stays_bounded(solver):
    """Energy never exceeds its initial value by more than 1 % in 20 s, and all invariants hold."""
    out = tank_20_s(solver)
    assert out["failure"] is None, out["failure"]
    assert abs(out["drift"]) < 0.01, out["drift"]


@pytest.mark.parametrize("solver", PRESSURE_SOLVERS)
def test_hydrostatic_tank_20_s_stays_at_rest(solver):
    """Still water stays still: after the first second no particle moves faster than 10 % of the
    free-fall speed sqrt(2 g d), and over the last 5 s none faster than 2 % of it. (WCSPH burst to
    0.63 m/s at t = 11 s while its artificial viscosity damped fluid-fluid pairs only: the mirrored wall
    pressure pumps energy into motion at the walls; effects.ArtificialViscosity.)"""
    out = tank_20_s(solver)
    assert out["failure"] is None, out["failure"]
    assert out["fastest"] < 0.1 * FREE_FALL, f"t={out['fastest_at']:.2f} s: {out['fastest']:.3g} m/s in still water"
    assert out["late"] < 0.02 * FREE_FALL, f"still moving at {out['late']:.3g} m/s after 15 s"


def wall_damping(sim, velocity) -> np.ndarray:
    """The part of the artificial-viscosity acceleration [m/s^2] that comes from the walls, with every
    particle moving at ``velocity``."""
    sim.update_neighbours()
    sim.compute_density()
    sim.state.velocities[:] = velocity
    av = next(e for e in sim.effects if e.name == "artificial_viscosity")
    acc = sim.pool.arrays["acceleration"][:sim.pool.n]
    out = []
    for walls in (1.0, 0.0):
        sim.set("artificial_viscosity.walls", walls)
        acc[:] = 0.0
        av.accelerate()
        out.append(acc.copy())
    return out[0] - out[1]


def test_artificial_viscosity_damps_motion_into_the_walls():
    """Fluid moving down into the tank's floor (and along its walls) is braked by the wall pairs of the
    artificial viscosity, and only where a wall is within reach; at rest, nothing."""
    sim = tank("wcsph")
    diff = wall_damping(sim, [0.0, 0.0, -0.1])
    near = sim.neighbours.wall_count[:sim.pool.n] > 0
    assert near.any() and (~near).any()
    assert (diff[near, 2] > 0.0).all() and not diff[~near].any()
    mass = sim.pool.arrays["mass"][:sim.pool.n]
    assert float(np.dot(mass, diff @ [0.0, 0.0, -0.1])) < 0.0  # it takes energy out
    assert not wall_damping(sim, [0.0, 0.0, 0.0]).any()


# ------------------------------------------------------------------------------ 7. zero gravity, edges
def blob(solver):
    """Two 6^3 blocks with no gravity and no walls in a 1 m box, one in the min corner, one in the max
    corner, with particles exactly on the domain faces there and on every other cell face: the
    spacing 1/16 m makes lattice points, cell faces (support 1/8 m) and domain faces exact binary
    fractions."""
    s = 1.0 / 16.0
    sim = make("hydrostatic_tank", solver, **{
        "fluid.spacing": s, "gravity": [0.0, 0.0, 0.0], "boundaries": [],
        "domain.min": [0.0, 0.0, 0.0], "domain.max": [1.0, 1.0, 1.0],
        "fluid_blocks": [{"type": "box", "min": [0.0, 0.0, 0.0], "max": [6 * s, 6 * s, 6 * s]},
                         {"type": "box", "min": [1 - 6 * s] * 3, "max": [1.0, 1.0, 1.0]}]})
    pos = sim.state.positions
    pos[:] = np.where(pos < 0.5, np.round(pos / s - 0.5), np.round(pos / s + 0.5)) * s  # 0..5 s, 11..16 s
    return sim


def jittered_blob(solver, **overrides):
    """A 6^3 blob jittered by 10 % of the spacing, in zero gravity in the middle of a 2 m box."""
    s = 1.0 / 16.0
    sim = make("hydrostatic_tank", solver, **{
        "fluid.spacing": s, "gravity": [0.0, 0.0, 0.0], "boundaries": [],
        "domain.min": [0.0, 0.0, 0.0], "domain.max": [2.0, 2.0, 2.0],
        "fluid_blocks": [{"type": "box", "min": [0.8125] * 3, "max": [0.8125 + 6 * s] * 3}], **overrides})
    sim.state.positions[:] += 0.1 * s * np.random.default_rng(0).uniform(-1.0, 1.0, (sim.pool.n, 3))
    return sim


def median_radius(sim) -> float:
    pos = sim.state.positions
    return float(np.median(np.linalg.norm(pos - pos.mean(0), axis=1)))


@pytest.mark.parametrize("solver", ["wcsph"])  # negative pressure (cohesion) is WCSPH's
def test_zero_gravity_blob_with_cohesion_relaxes_and_holds(solver):
    """With negative pressure allowed, the jittered blob relaxes in place: its median radius stays
    within 10 %, it never moves faster than 0.2 m/s, and it gains no energy (budget: its initial
    elastic energy)."""
    sim = jittered_blob(solver, **{"fluid.clamp_negative_pressure": False})
    radius0 = median_radius(sim)
    inv = checked(sim, density_bound=0.3)
    run(sim, 0.5, inv)
    assert abs(median_radius(sim) / radius0 - 1.0) < 0.1
    assert sim.stats()["max_speed"] < 0.2


def test_zero_gravity_blob_without_cohesion_disperses_without_blowing_apart(solver):
    """With pressure clamped at 0 (the default: no cohesion) nothing holds the blob together, so the
    push of its overlaps spreads it, but slowly (under 2 m/s; speed of sound 24 m/s) and with no
    energy gained. WCSPH's budget is its initial elastic energy; DFSPH removes the compression in its
    first step (a velocity kick), so its budget is the energy after that step."""
    sim = jittered_blob(solver)
    if solver != "wcsph":
        assert sim.step() > 0.0
    inv = checked(sim, density_bound=0.3)
    run(sim, 0.5, inv)
    assert sim.stats()["max_speed"] < 2.0


def test_particles_exactly_on_cell_and_domain_faces_stay_put(solver):
    """Unjittered blobs whose particles sit exactly on cell faces and on the domain's min and max faces:
    at rest density with no gravity nothing pushes, so nothing moves (round-off aside, which the clamp
    on the bare domain faces absorbs) and nothing leaves the domain."""
    sim = blob(solver)
    pos0 = sim.state.positions[rows_by_id(sim)].copy()
    assert (pos0 == 0.0).any(axis=0).all() and (pos0 == 1.0).any(axis=0).all()
    inv = checked(sim, clamp=False)
    run(sim, 0.2, inv)
    moved = np.abs(sim.state.positions[rows_by_id(sim)] - pos0).max()
    assert moved < 1e-6 * sim.spacing, moved


# ------------------------------------------------------------------------------ 8. dam break: spray on the floor
@pytest.mark.parametrize("solver", ["wcsph"])  # the kick came from WCSPH's pressure following density
def test_dam_break_shoots_nothing_off_the_floor(solver):
    """Spray falling onto the floor has no pressure, so the no-tunnelling guard stops it; stopped on the
    floor surface itself it sat half a spacing deeper in the wall shell than its neighbours, and when the
    flow arrived the wall's share of its density compressed it 4-5 % more than them: shot off the floor
    at 9.5 m/s at a/12 in 0.7 s (a/16: 11.9 m/s; 16 m/s in the 32k target run, out of the domain), twice
    the column's free-fall speed sqrt(2 g 2a) = 4.4 m/s. Stopped half a spacing off: 4.2-4.6 m/s (the
    splash is chaotic: the pair pass's summation order alone moves it), so the bound is 1.5x that speed."""
    a = 0.5
    sim = make("dam_break", solver, **{"fluid.spacing": a / 12})
    limit = 1.5 * math.sqrt(2 * 9.81 * 2 * a)
    fastest = 0.0
    while sim.time < 0.7:
        assert sim.step() > 0.0, sim.stats()["paused_reason"]
        up = float(sim.state.velocities[:, 2].max())
        if up > fastest:
            fastest, at = up, sim.time
    assert fastest < limit, f"t={at:.3f} s: a particle shot upward at {fastest:.2f} m/s"
    assert sim.stats()["clamp_count"] == 0


def test_dfsph_divergence_solve_never_adds_kinetic_energy():
    """Issue 6: the divergence-free solve is a projection, so it may only take kinetic energy out (no
    viscosity here to hide a gain). It was none while its error counted the wall term once and its
    correction twice (mirrored k_b): +1.0 J in the tank's first second, energy over budget at 0.74 s."""
    sim = tank("dfsph", **{"artificial_viscosity.alpha": 0.0})
    solve, gains = sim.solver._solve, []

    def kinetic(v):
        n = sim.pool.n
        return 0.5 * float((sim.pool.arrays["mass"][:n] * (v[:n] ** 2).sum(axis=1)).sum())

    def observed(vel, dt, divergence, *rest):
        before = kinetic(vel)
        result = solve(vel, dt, divergence, *rest)
        if divergence:
            gains.append(kinetic(vel) - before)
        return result

    sim.solver._solve = observed
    run(sim, 1.0, checked(sim, density_bound=0.3))
    assert len(gains) >= 400
    assert max(gains) <= 1e-9 * sum(abs(g) for g in gains), max(gains)


def test_dfsph_survives_a_short_step_after_long_ones():
    """Issue 6: a 0.1 ms step after 5 ms ones (advance()'s shortened last step) removed all the
    compression left by the last step within 0.1 ms: 113 m/s, worse at every retry of the step guard,
    paused (first seen on the 32k peer dam break: advance(0.15) paused); a 12^3 block here."""
    from fountain_sim.bench.peers import case_scene
    from fountain_sim.sph import Simulation

    sim = Simulation(case_scene("dfsph", n_side=12))
    while sim.time < 0.15:
        assert sim.step() > 0.0
    speed = sim.stats()["max_speed"]
    sim.advance(1e-4)
    s = sim.stats()
    assert not s["paused"], s["paused_reason"]
    assert s["rollbacks"] == 0 and s["max_speed"] < 1.5 * speed, (s["rollbacks"], s["max_speed"], speed)
