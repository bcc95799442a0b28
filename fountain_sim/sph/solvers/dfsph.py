"""Divergence-free SPH (Bender & Koschier 2015, "Divergence-free smoothed particle hydrodynamics";
2017, "Divergence-free SPH for incompressible and viscous fluids", IEEE TVCG 23(3), Alg. 1 and 2).

One step, in SPlisHSPlasH's ``TimeStepDFSPH`` order: neighbours and density; the factors D_i; the
divergence-free solve on the current velocities; the non-pressure effects; the time step; the
constant-density solve on the predicted velocities; then the engine's integration, walls and emission.
Both solves are iterations that correct velocities directly and stop on a mean-error tolerance:
Jacobi iterations, as SPlisHSPlasH's, or for the constant-density solve Gauss-Seidel sweeps
(``dfsph.sweep``, below); after at least
``dfsph.min_iterations`` (constant density, default 2, SPlisHSPlasH's minIterations) and
``dfsph.min_divergence_iterations`` (default 2; SPlisHSPlasH's divergence solve runs at least 1, which
here let the pressure of a tank at rest at 0.025 m drift from hydrostatic: an RMS error of 0.25 rho0 g H,
against 0.06 with 2) iterations.

Notation (normalised like SPlisHSPlasH): V_j = m_j / rho0 (fluid), V_b = psi_b / rho0 (Akinci wall
particles, static), grad W_ij = grad_i W(x_i - x_j). With a velocity potential k the correction is

    v_i -= s [ sum_j V_j (k_i + k_j) grad W_ij + sum_b V_b (k_i + k_b) grad W_ib ]     (2017 eq. 9, 12)

with the wall value mirrored and extrapolated hydrostatically, k_b = k_i + dt^2 g.(x_b - x_i) (as the
engine's WCSPH does; with Akinci's plain k_i a thick wall shell holds the fluid with half the force it
needs and a tank at rest churns). The Jacobi value that cancels particle i's own error e_i is
k_i = e_i / D_i with

    D_i = |G_i + 2 W_i|^2 + sum_j |V_j grad W_ij|^2,   G_i = sum_j V_j grad W_ij,
    W_i = sum_b V_b grad W_ib                         (2017 eq. 11: alpha_i = rho_i / D_i).

The errors count the wall term twice too, as the rate relative to the mirrored wall (the ghost moves
at -v_i, as its k_b mirrors k_i): then the correction is the adjoint of the error operator and a sweep
is a projection step that only takes kinetic energy out. With the wall counted once (Akinci's
density) and corrected twice a sweep added energy: +1.0 J in the frictionless tank's first second
(issue 6); SPlisHSPlasH counts and corrects it once, which holds the fluid with half the force.

Constant density: e_i = rho_i/rho0 + dt sum_j V_j (v_i - v_j).grad W_ij + 2 dt sum_b V_b v_i.grad W_ib - 1,
s = 1/dt, k in m^2; kappa_i = k_i / dt^2 [m^2/s^2] and the pressure p_i = kappa_i rho_i^2 / rho0 [Pa].
Divergence: e_i = D rho_i/Dt / rho0 [1/s] (the same two sums without dt), s = 1, k in m^2/s;
particles with fewer than 20 neighbours are left out (SPlisHSPlasH: their density is deficient, a
divergence solve would glue them).

The iteration is projected: the total k_i stays >= 0 (no pressure pulls a free surface together) and
an iteration may take back pressure an earlier one or the warm start put in, as IISPH clamps its
pressure (Ihmsen et al. 2014); a relaxation below 1 keeps the Jacobi sweep from overshooting (IISPH's
0.5; here 0.6: the peer dam break's constant-density solve 6.3 -> 5.2 iterations at 1 thread at a lower
mean compression, 0.0488 -> 0.0481 %, the tank's profile as before; 0.65 4.9 iterations, but 0.7 blew
the dam break up, so 0.6 keeps a margin; docs/speed.md, tenth session).
The stopping error is that problem's residual: |e_i| where particle i has pressure, max(e_i, 0) where
it has none. An iteration that starts within tolerance (once the least count is reached) is the last,
with no error pass after it to confirm: Jacobi knows the error from the pass its correction needs,
a Gauss-Seidel sweep sums the errors it meets. SPlisHSPlasH, as this solver did before, ends every
solve with an error pass; this saves one pass a solve where the solves stop at their least
iterations, at the same compression on the peer dam break (docs/speed.md, seventeenth session).

Gauss-Seidel (``dfsph_sweep``): particle by particle, the error from the velocities as they are, the
same projected k_i = max(ksum_i + e_i / D_i, 0) unrelaxed, and its change applied at once to v_i and,
opposite, to its neighbours' v_j. D_i is the error operator's diagonal, so an update cancels its own
particle's error exactly and takes kinetic energy out (by e_i^2 / 2 D_i): a projection, stable without
relaxation. Threads sweep slabs of the grid a support radius thick in three phases (``sweep_plan``):
slabs of one phase share no neighbourhood, so the result is the one-thread one. A sweep (it scatters to
the neighbours) costs about 1.3 Jacobi iterations, and pays where the solve needs more than its least
iterations: on the peer dam break at a tolerance of 0.035 %, 2.2 sweeps a step against 4.9 Jacobi
iterations at a lower mean compression (0.033 against 0.047 %), the pressure stage 10.9 -> 7.6 ms a step
at 2 threads (``fountain_bench peers`` runs sweeps, at SPlisHSPlasH's 0.05 %). At the default tolerance the solves of small tanks, dam breaks and the fountain stop at
their least iterations, where sweeps cost 8-25 % more a step (docs/speed.md, eleventh session); deeper
water takes more: the fountain over 0.15 m of basin water 4.5 Jacobi iterations a step against 2.0
sweeps, 6-9 % faster a step. So the default, ``auto``, iterates Jacobi while the solves stop at their
least iterations and sweeps from the step after the first that needed more (``DFSPH._sweeps``;
twenty-seventh session). The divergence solve, which stops at its least iterations, is always Jacobi
(with sweeps the peer case's divergence stage took 7.4 ms against 5.8). One least sweep
(``dfsph.min_iterations`` 1) left a tank at rest moving and its pressure profile off hydrostatic.

Warm start (2017 sec. 4.4): the divergence solve starts from half of last step's k, the
constant-density one from 0.6 of it, on every particle. SPlisHSPlasH applies it only where a particle
is compressing now, which costs an error pass per solve to find out; here the projected iterations take
back what a particle does not need, and the peer dam break took the same iterations (5.2 + 2.1) at the
same compression (0.047 %) without that pass, 5 % faster (docs/speed.md). The constant-density one was
off while it made the tank at rest churn (before issue 6's damping sound speed); with the adjoint
error it adds less energy to the frictionless tank than a cold start (+0.54 against +0.78 J in the
first second) and cut the peer dam break's iterations from 11.8 to 7.7 per step at the same
compression. 0.6 instead of 0.5 cuts them from 6.6 to 5.3 at the same
compression (0.047 %) and lowers the tank's pressure-profile error (0.050 -> 0.039 at 0.025 m); 0.75
broke the profile (0.28 at 0.0375 m) and 1.0 kept the tank at rest moving (0.11 m/s after 15 s) and
added energy to the frictionless one (docs/speed.md).
"""
from __future__ import annotations

import numba
import numpy as np
from numba import njit, prange

from ...settings import Setting
from ..effects import Viscosity, viscosity_from_rows
from ..grid import balanced_runs, reach_cells
from ..kernels import FASTMATH, LIGHT_PARALLEL_MIN, slot
from ..pairs import DEFAULT_ENTRIES, ENTRY_TYPES, PairCache
from .base import PressureSolver

#: particles with fewer fluid + wall neighbours get no divergence correction (SPlisHSPlasH, 3D)
MIN_DIVERGENCE_NEIGHBOURS = 20
#: d(k_i + k_b)/dk_i of a wall pair (the mirrored wall value), and so the weight of the wall term in the errors
WALL_MIRROR = 2.0
#: Jacobi relaxation (IISPH's omega; IISPH's 0.5 took a fifth more iterations, 0.7 diverged: module docstring)
RELAXATION = 0.6
#: blocks of particles whose residuals are summed apart, then in block order: the same sum at any thread
#: count and on any threading layer (a prange reduction's order follows TBB's dynamic scheduling, so two
#: identical runs could stop their solves after different iteration counts)
RESIDUAL_BLOCKS = 256


@njit(cache=True, parallel=True)
def dfsph_factors(n, fluid_sum, fluid_sq, wall_sum, out):
    """out_i = 1 / D_i [m^2] (0 for a particle without neighbours): the 2017 paper's alpha_i / rho_i,
    from the per-particle sums of the step's ``PairCache``."""
    if n < LIGHT_PARALLEL_MIN:
        for i in range(n):
            _factor_row(i, fluid_sum, fluid_sq, wall_sum, out)
    else:
        for i in prange(n):
            _factor_row(i, fluid_sum, fluid_sq, wall_sum, out)


@njit(cache=True, inline="always")
def _factor_row(i, fluid_sum, fluid_sq, wall_sum, out):
    gx, gy, gz = fluid_sum[i, 0], fluid_sum[i, 1], fluid_sum[i, 2]
    wx, wy, wz = wall_sum[i, 0], wall_sum[i, 1], wall_sum[i, 2]
    sx, sy, sz = gx + WALL_MIRROR * wx, gy + WALL_MIRROR * wy, gz + WALL_MIRROR * wz
    total = sx * sx + sy * sy + sz * sz + fluid_sq[i]
    out[i] = 1.0 / total if total > 0.0 else 0.0


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def dfsph_errors(vel, density, n, offset, nbr_count, wnbr_count, fluid, unit, wall_sum, rho0, dt, divergence,
                 factor, ksum, weight, k_out, partial):
    """One projected Jacobi update: the error e_i of particle i, its new total k_i = max(ksum_i + e_i / D_i, 0)
    and the change k_out_i = k_i - ksum_i to apply; returns the summed residual of this complementarity
    problem (|e_i| where particle i has pressure, max(e_i, 0) where it has none).

    divergence: e_i = D rho_i/Dt / rho0 [1/s] (0 target for a neighbour-deficient particle); else the
    predicted compression after moving dt with the current velocities, the compression already there
    counted with ``weight`` (``_jacobi``). Clamping the
    total, not the change, lets an iteration take back pressure that a warm start or an earlier
    iteration put in too much, as IISPH clamps its pressure (Ihmsen et al. 2014). The walls are static,
    so their part 2 sum_b V_b v_i.grad W_ib (mirrored, see the module docstring) is 2 v_i.wall_sum_i.
    ``offset`` and ``fluid`` are a ``PairCache``'s rows (j = i + offset, V_j grad W_ij = unit fluid).
    ``partial`` is scratch of RESIDUAL_BLOCKS values (the residual's per-block sums)."""
    blocks = min(RESIDUAL_BLOCKS, max(n, 1))
    size = (n + blocks - 1) // blocks
    for b in prange(blocks):
        part = 0.0
        for i in range(b * size, min(n, (b + 1) * size)):
            if divergence and nbr_count[i] + wnbr_count[i] < MIN_DIVERGENCE_NEIGHBOURS:
                k_out[i] = -ksum[i]  # left out: no error to find, none in the residual
                continue
            vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
            fluid_rate = 0.0
            for k in range(nbr_count[i]):
                j = slot(i + offset[i, k])
                fluid_rate += fluid[i, 0, k] * (vx - vel[j, 0]) + fluid[i, 1, k] * (vy - vel[j, 1]) + \
                    fluid[i, 2, k] * (vz - vel[j, 2])
            rate = unit * fluid_rate + WALL_MIRROR * (vx * wall_sum[i, 0] + vy * wall_sum[i, 1] + vz * wall_sum[i, 2])
            e = rate if divergence else weight * (density[i] / rho0 - 1.0) + dt * rate
            k_out[i] = max(ksum[i] + RELAXATION * e * factor[i], 0.0) - ksum[i]
            part += abs(e) if ksum[i] > 0.0 else max(e, 0.0)
        partial[b] = part
    total = 0.0
    for b in range(blocks):
        total += partial[b]
    return total


@njit(cache=True, inline="always")
def _wall_stiffness(k, lift):
    """k_i + k_b of a wall pair: the wall value extrapolated hydrostatically from the fluid particle,
    k_b = max(k_i + lift, 0) with lift = c g.(x_b - x_i) (the pairwise form of Adami et al. 2012
    eq. 27, as the engine's WCSPH does); no wall pressure where the particle has none."""
    if k <= 0.0:
        return 0.0
    return k + max(k + lift, 0.0)


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _add_wall_term(ax, ay, az, i, old, new, lift, s, wnbr_count, wall, wall_up, wall_sum, wall_up_sum, wall_up_min):
    """(ax, ay, az) plus s x particle i's wall part of the correction as its total k goes from ``old`` to
    ``new``: sum_b V_b ((K_i + K_b) - (K'_i + K'_b)) grad W_ib with the wall values of ``_wall_stiffness``
    (c = ``lift``). Where no wall value is cut at 0 (K + c min_b g.(x_b - x_i) >= 0 for both totals, the
    usual case below the surface) the sum is linear in K: [K > 0] (2 K wall_sum_i + c wall_up_sum_i);
    only other particles walk their wall row. ``dfsph_correct`` and ``_gs_update`` both add it."""
    low = lift * wall_up_min[i]
    if (old <= 0.0 or old + low >= 0.0) and (new <= 0.0 or new + low >= 0.0):
        on_new = 1.0 if new > 0.0 else 0.0
        on_old = 1.0 if old > 0.0 else 0.0
        c2 = 2.0 * (on_new * new - on_old * old)
        cu = lift * (on_new - on_old)
        ax += s * (c2 * wall_sum[i, 0] + cu * wall_up_sum[i, 0])
        ay += s * (c2 * wall_sum[i, 1] + cu * wall_up_sum[i, 1])
        az += s * (c2 * wall_sum[i, 2] + cu * wall_up_sum[i, 2])
    else:
        for kk in range(wnbr_count[i]):
            up = lift * wall_up[i, kk]
            both = s * (_wall_stiffness(new, up) - _wall_stiffness(old, up))
            ax += wall[i, 0, kk] * both
            ay += wall[i, 1, kk] * both
            az += wall[i, 2, kk] * both
    return ax, ay, az


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def dfsph_correct(n, offset, nbr_count, wnbr_count, fluid, unit, wall, wall_up, wall_sum, wall_up_sum, wall_up_min,
                  ksum, k, scale, lift, vel):
    """Apply the change k to the totals ksum (and add it to them):

    v_i -= scale [sum_j V_j (k_i + k_j) grad W_ij + sum_b V_b ((K_i + K_b) - (K'_i + K'_b)) grad W_ib]

    (2017 eq. 9 and 12; K = ksum + k, K' = ksum, the wall sum from ``_add_wall_term``). The symmetric
    fluid form conserves momentum between pairs. It reads k and its own ksum_i only, so it updates ksum
    in place. ``offset``, ``fluid`` and ``unit`` as in ``dfsph_errors``."""
    for i in prange(n):
        ki = k[i]
        fx = 0.0
        fy = 0.0
        fz = 0.0
        for kk in range(nbr_count[i]):
            both = ki + k[slot(i + offset[i, kk])]
            fx += fluid[i, 0, kk] * both
            fy += fluid[i, 1, kk] * both
            fz += fluid[i, 2, kk] * both
        ax = unit * fx
        ay = unit * fy
        az = unit * fz
        if ki != 0.0 and wnbr_count[i] > 0:
            ax, ay, az = _add_wall_term(ax, ay, az, i, ksum[i], ksum[i] + ki, lift, 1.0, wnbr_count, wall, wall_up,
                                        wall_sum, wall_up_sum, wall_up_min)
        ksum[i] += ki
        vel[i, 0] -= scale * ax
        vel[i, 1] -= scale * ay
        vel[i, 2] -= scale * az


#: the ways an iteration of the constant-density solve updates the particles (``dfsph.sweep``)
SWEEPS = ("auto", "gauss_seidel", "jacobi")
#: the slab axes of a Gauss-Seidel sweep (``sweep_plan``)
SWEEP_Z, SWEEP_Y = 0, 1
#: the workers ``sweep_plan`` balances its slabs for, whatever numba's thread count: the sweep order,
#: and so the result, is then the same on any thread count
PLAN_WORKERS = 2


@njit(cache=True)
def sweep_plan(cell, n, dims, thick, occupied, m, cell_start):
    """The slabs of a Gauss-Seidel sweep: slabs of ``thick`` cell layers in z, rows in y through all
    layers, or runs of the sorted particles (``grid.balanced_runs``: 3 PLAN_WORKERS runs of equal
    counts, where the water is deep enough), whichever shares the particles out better between
    PLAN_WORKERS threads over three phases (slab s in phase s mod 3; each thread sweeps its band of
    adjacent slabs, ``sweep_bands``). With ``thick`` cells at least a support radius h, two slabs of one
    phase lie two slabs (>= 2 h) apart, so no particle is a neighbour of both: threads sweep them at
    once without touching one velocity; two runs of one phase, where the two runs between them span more
    than twice ``grid.reach_cells``. The runs cut where the particles are, not on the layers, for water
    in few layers of uneven counts (the peer dam break's block, 16 layers tall). Returns (starts, ends, first,
    slabs): slab s is the sorted particle runs r in first[s]..first[s+1]-1, each starts[r]..ends[r]-1,
    in ascending order (its layers bottom up). ``occupied`` and ``cell_start``: the grid's m occupied
    cells in sorted order and their first slots (``UniformGrid.occupied_cells``), which the plan walks
    instead of the particles (the same plan: the peer dam break's at 0.5 s 0.14 -> 0.09 ms)."""
    plane = dims[0] * dims[1]
    nz = (dims[2] + thick - 1) // thick
    ny = (dims[1] + thick - 1) // thick
    in_z = np.zeros(nz, dtype=np.int64)
    in_y = np.zeros(ny, dtype=np.int64)
    for q in range(m):
        c = occupied[q]
        held = cell_start[q + 1] - cell_start[q]
        in_z[c // plane // thick] += held
        in_y[(c // dims[0]) % dims[1] // thick] += held
    cost = np.zeros(2, dtype=np.int64)
    for axis in range(2):
        counts = in_z if axis == SWEEP_Z else in_y
        band = _bands(counts, PLAN_WORKERS)  # each worker's band as sweep_bands cuts it
        for phase in range(3):
            most = 0
            for w in range(PLAN_WORKERS):
                load = 0
                for s in range(band[w] + (phase - band[w]) % 3, band[w + 1], 3):
                    load += counts[s]
                most = max(most, load)
            cost[axis] += most
    axis = SWEEP_Y if cost[SWEEP_Y] < cost[SWEEP_Z] else SWEEP_Z
    cuts = np.empty(3 * PLAN_WORKERS + 1, dtype=np.int64)
    critical = balanced_runs(cell, n, 3, PLAN_WORKERS, 2 * reach_cells(dims, thick), cuts)
    if 0 <= critical < cost[axis]:  # one run a slab
        return cuts[:-1].copy(), cuts[1:].copy(), np.arange(3 * PLAN_WORKERS + 1), 3 * PLAN_WORKERS
    slabs = ny if axis == SWEEP_Y else nz
    # the runs of equal slab in sorted order (one per slab in z; one per layer and slab in y)
    starts = np.empty(max(m, 1), dtype=np.int64)
    ends = np.empty(max(m, 1), dtype=np.int64)
    slab_of = np.empty(max(m, 1), dtype=np.int64)
    runs = 0
    cur = -1
    for q in range(m):
        c = occupied[q]
        s = c // plane // thick if axis == SWEEP_Z else (c // dims[0]) % dims[1] // thick
        if s != cur:
            if runs > 0:
                ends[runs - 1] = cell_start[q]
            starts[runs] = cell_start[q]
            slab_of[runs] = s
            runs += 1
            cur = s
    if runs > 0:
        ends[runs - 1] = n
    # the runs by slab, in sorted order within a slab (a counting sort)
    first = np.zeros(slabs + 1, dtype=np.int64)
    for r in range(runs):
        first[slab_of[r] + 1] += 1
    for s in range(slabs):
        first[s + 1] += first[s]
    fill = first[:-1].copy()
    out_starts = np.empty(max(runs, 1), dtype=np.int64)
    out_ends = np.empty(max(runs, 1), dtype=np.int64)
    for r in range(runs):
        q = fill[slab_of[r]]
        out_starts[q] = starts[r]
        out_ends[q] = ends[r]
        fill[slab_of[r]] = q + 1
    return out_starts, out_ends, first, slabs


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _gs_update(i, offset, nbr_count, wnbr_count, fluid, unit, wall, wall_up, wall_sum, wall_up_sum, wall_up_min,
               density, rho0, dt, divergence, factor, weight, mass, inv_mass, scale, lift, vel, ksum):
    """Particle i's Gauss-Seidel update: its error e_i from the velocities as they are now, its new
    total k_i = max(ksum_i + e_i / D_i, 0), and the change applied at once to v_i and to its
    neighbours' v_j (the terms of ``dfsph_correct``'s sum that hold k_i). e_i / D_i cancels i's own
    error exactly (D_i is the error operator's diagonal), so each update is a projection. Returns the
    error's part of the residual (as ``dfsph_errors`` counts it) before the update."""
    vx, vy, vz = vel[i, 0], vel[i, 1], vel[i, 2]
    fluid_rate = 0.0
    sx = 0.0
    sy = 0.0
    sz = 0.0
    for k in range(nbr_count[i]):
        j = slot(i + offset[i, k])
        f0 = fluid[i, 0, k]
        f1 = fluid[i, 1, k]
        f2 = fluid[i, 2, k]
        fluid_rate += f0 * (vx - vel[j, 0]) + f1 * (vy - vel[j, 1]) + f2 * (vz - vel[j, 2])
        sx += f0
        sy += f1
        sz += f2
    rate = unit * fluid_rate + WALL_MIRROR * (vx * wall_sum[i, 0] + vy * wall_sum[i, 1] + vz * wall_sum[i, 2])
    old = ksum[i]
    if divergence:
        if nbr_count[i] + wnbr_count[i] < MIN_DIVERGENCE_NEIGHBOURS:
            e = 0.0
            new = 0.0
        else:
            e = rate
            new = max(old + e * factor[i], 0.0)
    else:
        e = weight * (density[i] / rho0 - 1.0) + dt * rate
        new = max(old + e * factor[i], 0.0)
    part = abs(e) if old > 0.0 else max(e, 0.0)
    dk = new - old
    if dk == 0.0:
        return part
    c = scale * dk * unit
    ax = c * sx
    ay = c * sy
    az = c * sz
    # V_i grad W_ji = -(m_i / m_j) V_j grad W_ij: the pair's two terms stay opposite (momentum)
    ci = c * mass[i]
    for k in range(nbr_count[i]):
        j = slot(i + offset[i, k])
        r = ci * inv_mass[j]
        vel[j, 0] += r * fluid[i, 0, k]
        vel[j, 1] += r * fluid[i, 1, k]
        vel[j, 2] += r * fluid[i, 2, k]
    if wnbr_count[i] > 0:
        ax, ay, az = _add_wall_term(ax, ay, az, i, old, new, lift, scale, wnbr_count, wall, wall_up, wall_sum,
                                    wall_up_sum, wall_up_min)
    ksum[i] = new
    vel[i, 0] -= ax
    vel[i, 1] -= ay
    vel[i, 2] -= az
    return part


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def dfsph_sweep(starts, ends, first, slabs, workers, offset, nbr_count, wnbr_count, fluid, unit, wall, wall_up,
                wall_sum, wall_up_sum, wall_up_min, density, rho0, dt, divergence, factor, weight, mass, inv_mass, scale,
                lift, vel, ksum, partial):
    """One projected Gauss-Seidel sweep over ``sweep_plan``'s slabs: three phases, each of the
    ``workers`` threads taking the slabs of a phase within its band (``sweep_bands``), a slab's particles
    in sorted order. Slabs of a phase share no particle's neighbourhood, so the result is the one-thread
    result. Returns the residual the sweep met (each particle's error just before its update, as
    ``dfsph_errors`` sums it), summed per slab into ``partial`` (``slabs`` values) and then in slab
    order: the same sum at any thread count."""
    band = sweep_bands(starts, ends, first, slabs, workers)
    for phase in range(3):
        for w in prange(workers):
            for s in range(band[w] + (phase - band[w]) % 3, band[w + 1], 3):
                part = 0.0
                for r in range(first[s], first[s + 1]):
                    for i in range(starts[r], ends[r]):
                        part += _gs_update(i, offset, nbr_count, wnbr_count, fluid, unit, wall, wall_up, wall_sum,
                                           wall_up_sum, wall_up_min, density, rho0, dt, divergence, factor, weight,
                                           mass, inv_mass, scale, lift, vel, ksum)
                partial[s] = part
    total = 0.0
    for s in range(slabs):
        total += partial[s]
    return total


@njit(cache=True)
def sweep_bands(starts, ends, first, slabs, workers):
    """The slabs each of ``workers`` threads sweeps: one band of adjacent slabs each, band[w]..band[w+1]-1,
    of about equal particle counts (``_bands``), the same in every phase. A thread then sweeps one region
    of the water in all three phases and the velocities it writes stay in its core's cache: dealing each
    phase's slabs round the threads (every workers-th slab) moved them between the cores from phase to
    phase, and the peer dam break's sweep at 0.5 s took 1.44-1.56 ms at 2 threads against 1.31-1.34 in
    bands (2.2-2.4 at 1 thread; docs/speed.md, *Twenty-eighth session*)."""
    sizes = np.zeros(slabs, dtype=np.int64)
    for s in range(slabs):
        for r in range(first[s], first[s + 1]):
            sizes[s] += ends[r] - starts[r]
    return _bands(sizes, workers)


@njit(cache=True)
def _bands(sizes, workers):
    """Cut slabs of the given particle counts into ``workers`` bands of adjacent slabs, band[w]..band[w+1]-1:
    band w ends after the first slab at which the slabs so far hold (w + 1) / workers of the particles."""
    total = sizes.sum()
    band = np.empty(workers + 1, dtype=np.int64)
    band[0] = 0
    seen = 0
    w = 1
    for s in range(sizes.size):
        seen += sizes[s]
        while w < workers and seen * workers >= w * total:
            band[w] = s + 1
            w += 1
    band[w:] = sizes.size
    return band


@njit(cache=True, parallel=True)
def _predict(vel, acc, n, dt, out):
    """out = v + dt a: the velocity after the non-pressure effects."""
    if n < LIGHT_PARALLEL_MIN:
        for i in range(n):
            _predict_row(vel, acc, i, dt, out)
    else:
        for i in prange(n):
            _predict_row(vel, acc, i, dt, out)


@njit(cache=True, inline="always")
def _predict_row(vel, acc, i, dt, out):
    for a in range(3):
        out[i, a] = vel[i, a] + dt * acc[i, a]


@njit(cache=True, parallel=True)
def _finish(vel, vstar, n, dt, acc, ksum, density, rho0, kappa, pressure):
    """a = (v* - v) / dt, so the engine's integration lands on the corrected velocity; kappa = k / dt^2
    [m^2/s^2] for the warm start; p = kappa rho^2 / rho0 [Pa]."""
    inv_dt = 1.0 / dt
    if n < LIGHT_PARALLEL_MIN:
        for i in range(n):
            _finish_row(vel, vstar, i, inv_dt, acc, ksum, density, rho0, kappa, pressure)
    else:
        for i in prange(n):
            _finish_row(vel, vstar, i, inv_dt, acc, ksum, density, rho0, kappa, pressure)


@njit(cache=True, inline="always")
def _finish_row(vel, vstar, i, inv_dt, acc, ksum, density, rho0, kappa, pressure):
    for a in range(3):
        acc[i, a] = (vstar[i, a] - vel[i, a]) * inv_dt
    kappa[i] = ksum[i] * inv_dt * inv_dt
    pressure[i] = kappa[i] * density[i] * density[i] / rho0


@njit(cache=True, parallel=True)
def _warm(previous, n, fraction, out):
    """out_i = fraction * previous_i."""
    if n < LIGHT_PARALLEL_MIN:
        for i in range(n):
            out[i] = fraction * previous[i]
    else:
        for i in prange(n):
            out[i] = fraction * previous[i]


@njit(cache=True)
def _start_solve(n, offset, cnt, wcnt, fluid, unit, wall, wall_up, wall_sum, wall_up_sum, wall_up_min, dt, dt_last,
                 divergence, warm, warm_fraction, vel, ksum, k):
    """A solve's constants, (scale, lift, per_step, weight) as ``_jacobi`` describes them, after zeroing
    ``ksum`` and applying ``warm_fraction`` of ``warm`` (the warm start); ``_jacobi`` and
    ``_gauss_seidel`` start with it."""
    scale = 1.0 if divergence else 1.0 / dt
    # the hydrostatic wall extrapolation belongs to pressure, k = kappa dt^2 (none in the divergence solve)
    lift = 0.0 if divergence else dt * dt
    per_step = dt if divergence else 1.0  # the divergence error is a rate: x dt
    weight = min(1.0, 2.0 * dt / dt_last) if dt_last > 0.0 else 1.0
    ksum[:n] = 0.0
    if warm_fraction > 0.0:
        _warm(warm, n, warm_fraction, k)
        dfsph_correct(n, offset, cnt, wcnt, fluid, unit, wall, wall_up, wall_sum, wall_up_sum, wall_up_min, ksum, k,
                      scale, lift, vel)
    return scale, lift, per_step, weight


@njit(cache=True)
def _jacobi(n, offset, cnt, wcnt, fluid, unit, wall, wall_up, wall_sum, wall_up_sum, wall_up_min, density, rho0, dt,
            dt_last, divergence, factor, warm, warm_fraction, tolerance, min_iterations, max_iterations, vel, ksum, k):
    """Jacobi iterations on ``vel`` until the mean error (x dt for divergence) <= tolerance, at least
    ``min_iterations`` and at most ``max_iterations``: the solve stops before a correction when its error
    pass finds the error within tolerance, or after the correction that pass led to (the last
    iteration started within tolerance; no pass to confirm). Returns (iterations, mean error of the
    last error pass) and leaves the accumulated k in ``ksum``. One compiled loop: no interpreter work
    between sweeps. ``warm_fraction`` > 0 first applies that fraction of ``warm`` (SPlisHSPlasH's
    warmstartPressureSolve, on every particle: see the module docstring).

    The constant-density solve counts the compression already there with weight min(1, 2 dt / dt_last):
    the velocity it takes is about compression x h / dt, so a step much shorter than the last one
    (an advance() over less than a step, the step guard's retries) removing it all would shoot particles
    out (issue 6: 113 m/s from a 0.1 ms step after 5 ms ones, worse at every retry). Removing it no
    faster than a step of half the last one would keeps that velocity bounded; steps longer than half
    the last (every step the CFL controller takes on its own) are unchanged. ``dt_last`` is the
    solver's reference step (``DFSPH.compression_step``), which follows a drop in the step over the
    time that elapses, not in one step."""
    scale, lift, per_step, weight = _start_solve(n, offset, cnt, wcnt, fluid, unit, wall, wall_up, wall_sum, wall_up_sum,
                                                 wall_up_min, dt, dt_last, divergence, warm, warm_fraction, vel, ksum, k)
    partial = np.empty(RESIDUAL_BLOCKS)
    iterations, error = 0, 0.0
    while iterations < max_iterations:
        total = dfsph_errors(vel, density, n, offset, cnt, wcnt, fluid, unit, wall_sum, rho0, dt, divergence, factor,
                             ksum, weight, k, partial)
        error = total / n * per_step
        if error <= tolerance and iterations >= min_iterations:
            break
        dfsph_correct(n, offset, cnt, wcnt, fluid, unit, wall, wall_up, wall_sum, wall_up_sum, wall_up_min, ksum, k,
                      scale, lift, vel)
        iterations += 1
        if error <= tolerance and iterations >= min_iterations:
            break  # this iteration started within tolerance: the solve is done without an error pass to tell
    return iterations, error


@njit(cache=True)
def _gauss_seidel(starts, ends, first, slabs, workers, n, offset, cnt, wcnt, fluid, unit, wall, wall_up, wall_sum,
                  wall_up_sum, wall_up_min, density, rho0, dt, dt_last, divergence, factor, mass, inv_mass, warm,
                  warm_fraction, tolerance, min_iterations, max_iterations, vel, ksum, k):
    """``_jacobi``'s solve with Gauss-Seidel sweeps (``dfsph_sweep``) for its iterations: the same
    warm start, tolerance and weight. Once it has swept its least count, it stops when the last sweep
    met its particles within tolerance (the residual the sweep sums), else when an error pass
    (``dfsph_errors``) finds the state within it. Returns (sweeps, mean error: of that pass, or the
    last sweep's)."""
    scale, lift, per_step, weight = _start_solve(n, offset, cnt, wcnt, fluid, unit, wall, wall_up, wall_sum, wall_up_sum,
                                                 wall_up_min, dt, dt_last, divergence, warm, warm_fraction, vel, ksum, k)
    partial = np.empty(RESIDUAL_BLOCKS)
    swept = np.empty(max(slabs, 1))
    iterations, error, swept_error = 0, 0.0, np.inf
    while True:
        if iterations >= min_iterations or iterations >= max_iterations:
            if swept_error <= tolerance and iterations >= min_iterations:
                error = swept_error  # the last sweep met its particles within tolerance: done
                break
            total = dfsph_errors(vel, density, n, offset, cnt, wcnt, fluid, unit, wall_sum, rho0, dt, divergence,
                                 factor, ksum, weight, k, partial)
            error = total / n * per_step
            if (error <= tolerance and iterations >= min_iterations) or iterations >= max_iterations:
                break
        swept_error = dfsph_sweep(starts, ends, first, slabs, workers, offset, cnt, wcnt, fluid, unit, wall, wall_up,
                                  wall_sum, wall_up_sum, wall_up_min, density, rho0, dt, divergence, factor, weight, mass,
                                  inv_mass, scale, lift, vel, ksum, swept) / n * per_step
        iterations += 1
    return iterations, error


class DFSPH(PressureSolver):
    """Constant-density and divergence-free solves around the effects (SPlisHSPlasH's TimeStepDFSPH)."""

    name = "dfsph"
    #: the Laplacian viscosity: its weights are filled with the pair rows and its pass reads them
    #: (``effects.viscosity_from_rows``), after the divergence solve as the effect's own pass ran
    ABSORBS = (Viscosity,)
    SETTINGS = (
        Setting("dfsph.density_tolerance", "float", 0.001,
                "stop the constant-density solve when the mean predicted compression is below this, "
                "or after an iteration that started below it (fraction of rho0: 0.001 = 0.1 %)",
                minimum=1e-7, maximum=0.5),
        Setting("dfsph.divergence_tolerance", "float", 0.01,
                "stop the divergence solve when mean(D rho/Dt / rho0) * dt is below this, or after an iteration "
                "that started below it", minimum=1e-7, maximum=1.0),
        Setting("dfsph.sweep", "str", "auto",
                "how an iteration of the constant-density solve updates the particles: jacobi (all from the "
                "same velocities, relaxed: SPlisHSPlasH's; cheaper where the solve stops at its least "
                "iterations), gauss_seidel (each particle's correction applied at once, slabs of the grid "
                "swept in parallel: less than half the iterations at tight tolerances; docs/speed.md, eleventh "
                "session), or auto (jacobi until a solve needs more than its least iterations, gauss_seidel "
                "from then on; twenty-seventh session)",
                choices=SWEEPS),
        Setting("dfsph.max_iterations", "int", 100, "iteration cap of each solve", minimum=1, maximum=10000),
        Setting("dfsph.min_iterations", "int", 2,
                "least iterations (or sweeps) of the constant-density solve, whatever its error (SPlisHSPlasH's "
                "minIterations)", minimum=0, maximum=10000),
        Setting("dfsph.min_divergence_iterations", "int", 2,
                "least iterations of the divergence solve (SPlisHSPlasH's is 1: faster, but here the pressure of "
                "fine tanks at rest drifts from hydrostatic; docs/speed.md, eighth session)",
                minimum=0, maximum=10000),
        Setting("dfsph.pair_rows", "str", DEFAULT_ENTRIES,
                "how the per-pair kernel gradients V_j grad W_ij that both solves read are stored: fixed16 "
                "(16-bit fixed point, 8 bytes a pair with the neighbour, each entry within 1.5e-5 of the largest "
                "one: fastest where the rows outgrow the caches; docs/speed.md, ninth session), float32, or "
                "float64 (exact, the wall rows too: the reference the accuracy sweep prices the others "
                "against)", choices=tuple(ENTRY_TYPES)),
        Setting("dfsph.divergence_solve", "bool", True, "run the divergence-free solve (Bender & Koschier 2017)"),
        Setting("dfsph.warm_start", "bool", True, "start the divergence solve from the previous step's stiffness"),
        Setting("dfsph.warm_start_density", "bool", True,
                "start the constant-density solve from the previous step's stiffness too"),
    )
    #: the fraction of last step's k the divergence solve's warm start applies (SPlisHSPlasH's 0.5)
    WARM_START_FRACTION = 0.5
    #: the same for the constant-density solve (see the module docstring for 0.5, 0.6, 0.75 and 1.0)
    WARM_START_FRACTION_DENSITY = 0.6
    #: more work per particle than WCSPH, so more threads pay earlier: the peer dam break scaled to 8,000
    #: particles took 13.9 ms per step on 1 thread and 12.6-14.3 on 2, at 15,625 29-30 against 22
    #: (2026-12-14, the DFSPH runs of ``fountain_bench peers --no-peer``'s case at those sizes)
    parallel_min_particles = 8000

    def __init__(self, sim):
        super().__init__(sim)
        #: iterations of the last divergence solve
        self.divergence_iterations = 0
        #: mean predicted compression the last constant-density solve reached (fraction of rho0)
        self.density_error = 0.0
        #: mean(D rho/Dt / rho0) * dt the last divergence solve reached
        self.divergence_error = 0.0
        #: [s] the step the constant-density solve removes the compression at most as fast as (``_jacobi``'s
        #: dt_last): the last step, or, after a drop, the step before it less the time since. One step's
        #: memory let the second step after a drop remove all of it: a viscosity jump to its maximum cut the
        #: fountain's step from 2 ms to 31 us, and its second 31 us step added 7 J to 94 J (the stability
        #: suite's energy budget); shrinking by the elapsed time, the compression left goes as the square of
        #: this step and the velocity it takes stays bounded (0 at the start: no compression to weigh)
        self.compression_step = 0.0
        #: whether this (or, between steps, the last) step's constant-density solve sweeps Gauss-Seidel
        #: (``_sweeps``)
        self.sweeping = False
        self._capacity = 0
        #: V_j grad W_ij per neighbour pair of the current step
        self.pairs = PairCache()

    def _buffers(self) -> None:
        """Per-particle arrays: warm-start values as pool fields (they follow reorder and retire),
        scratch arrays sized to the pool."""
        pool = self.sim.pool
        self.kappa = pool.add_field("dfsph_kappa")      # [m^2/s^2], constant-density stiffness
        self.kappa_v = pool.add_field("dfsph_kappa_v")  # [m^2/s], divergence stiffness * dt
        if pool.capacity > self._capacity:
            self._capacity = pool.capacity
            self.factor = np.zeros(pool.capacity)
            self.k = np.zeros(pool.capacity)
            self.ksum = np.zeros(pool.capacity)
            self.vstar = np.zeros((pool.capacity, 3))
            self.inv_mass = np.zeros(pool.capacity)

    def _solve(self, vel, dt: float, divergence: bool, warm: np.ndarray, tolerance: float,
               dt_last: float) -> tuple[int, float]:
        """The solve's iterations on ``vel`` over this step's ``PairCache``: Jacobi (``_jacobi``), or for the
        constant-density solve, when this step sweeps (``self.sweeping``), sweeps over this step's plan
        (``_gauss_seidel``); ``dt_last`` [s] as ``_jacobi`` takes it."""
        sim, v, c, nl = self.sim, self.sim.values, self.pairs, self.sim.neighbours
        a = sim.pool.arrays
        on = v["dfsph.warm_start" if divergence else "dfsph.warm_start_density"]
        fraction = (self.WARM_START_FRACTION if divergence else self.WARM_START_FRACTION_DENSITY) if on else 0.0
        least = v["dfsph.min_divergence_iterations" if divergence else "dfsph.min_iterations"]
        rows = (sim.pool.n, c.index, nl.count, nl.wall_count, c.fluid, c.unit, c.wall, c.wall_up, c.wall_sum,
                c.wall_up_sum, c.wall_up_min, a["density"], v["fluid.rest_density"], dt, dt_last, divergence,
                self.factor)
        rest = (warm, fraction, tolerance, least, v["dfsph.max_iterations"], vel, self.ksum, self.k)
        if not divergence and self.sweeping:
            starts, ends, first, slabs = self.plan
            iterations, error = _gauss_seidel(starts, ends, first, slabs, numba.get_num_threads(), *rows,
                                              a["mass"], self.inv_mass, *rest)
        else:
            iterations, error = _jacobi(*rows, *rest)
        sim.count("divergence" if divergence else "pressure", iterations)  # stats()['calls']: iterations so far
        return iterations, error

    def _sweeps(self) -> bool:
        """Whether this step's constant-density solve sweeps Gauss-Seidel: ``dfsph.sweep`` gauss_seidel, or
        auto once a solve has taken more than its least iterations. A sweep costs about 1.3 Jacobi
        iterations and leaves about half the error, so sweeps pay where Jacobi needs more than its least
        iterations (deep water: the fountain over 0.15 m of basin water took 4.5 Jacobi iterations a
        step) and cost where it stops at them (shallow water: the pressure stage up to a tenth dearer;
        docs/speed.md, *Twenty-seventh session*). Not back: the two stop at their least on different
        pressures, and a tank at rest whose steps went back and forth churned (0.0375 m: a
        pressure-profile error of 0.53 rho0 g H and 0.066 m/s, against 0.06 and 0.015 either way)."""
        v = self.sim.values
        mode = v["dfsph.sweep"]
        return mode == "gauss_seidel" or (mode == "auto" and (self.sweeping or
                                                              self.iterations > v["dfsph.min_iterations"]))

    def damping_sound_speed(self) -> float:
        """The speed of sound whose CFL step is this step: cfl spacing / dt [m/s]. DFSPH has no sound
        speed, and Monaghan's artificial viscosity with c = 0 damped nothing (issue 6: the tank at rest
        gained energy and never settled); this gives it the strength it has in a WCSPH run at the same
        step."""
        sim, v = self.sim, self.sim.values
        dt = sim.dt if sim.dt > 0.0 else v["time.dt_max"]
        return v["time.cfl"] * sim.spacing / dt

    def step(self) -> float:
        sim, v = self.sim, self.sim.values
        rho0 = v["fluid.rest_density"]
        sim.update_neighbours()
        sim.compute_density()
        self._buffers()
        n = sim.pool.n
        a = sim.pool.arrays
        if n == 0:
            sim.apply_effects()
            dt = sim.choose_dt(0.0)
            sim.integrate(dt)
            sim.enforce_boundaries(dt)
            sim.emit(dt)
            return dt
        nu = Viscosity.absorbed_nu(sim)
        with sim.timed("pairs"):
            self.pairs.update(sim, v["dfsph.pair_rows"], viscous=nu > 0.0)
            c = self.pairs
            dfsph_factors(n, c.fluid_sum, c.fluid_sq, c.wall_sum, self.factor)
            self.sweeping = self._sweeps()
            if self.sweeping:
                self.plan = sweep_plan(sim.grid.cell, n, sim.grid.dims, sim.grid.reach, *sim.grid.occupied_cells())
                np.divide(1.0, a["mass"][:n], out=self.inv_mass[:n])
        with sim.timed("divergence"):
            if v["dfsph.divergence_solve"]:
                dt_prev = sim.dt if sim.dt > 0.0 else v["time.dt_max"]
                self.divergence_iterations, self.divergence_error = self._solve(
                    a["velocity"], dt_prev, True, self.kappa_v, v["dfsph.divergence_tolerance"], sim.dt)
                self.kappa_v[:n] = self.ksum[:n]
            else:
                self.divergence_iterations, self.divergence_error = 0, 0.0
        sim.apply_effects()
        if nu > 0.0:
            with sim.timed("forces"):
                viscosity_from_rows(a["velocity"], n, c.index, sim.neighbours.count, c.viscous, nu, a["acceleration"])
                sim.count(Viscosity.name)
        dt = sim.choose_dt(0.0)
        with sim.timed("pressure"):
            _predict(a["velocity"], a["acceleration"], n, dt, self.vstar)
            np.multiply(self.kappa[:n], dt * dt, out=self.k[:n])
            reference = self.compression_step
            self.iterations, self.density_error = self._solve(self.vstar, dt, False, self.k,
                                                              v["dfsph.density_tolerance"], reference)
            self.compression_step = max(dt, reference - dt)
            _finish(a["velocity"], self.vstar, n, dt, a["acceleration"], self.ksum, a["density"], rho0,
                    self.kappa, a["pressure"])
        sim.integrate(dt)
        sim.enforce_boundaries(dt)
        sim.emit(dt)
        return dt
