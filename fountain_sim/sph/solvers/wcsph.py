"""Weakly compressible SPH (Monaghan 1994; Becker & Teschner 2007): pressure from an equation of
state, then the symmetric pressure force, which conserves linear momentum pairwise. A scene's Laplacian
viscosity is added in the same pass (``WCSPH.absorbs``)."""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from ...settings import Setting
from ..effects import Viscosity, viscosity_weight
from ..kernels import FASTMATH, LIGHT_PARALLEL_MIN, kernel_grad_factor, slot
from .base import PressureSolver

TAIT_EXPONENT = 7.0


@njit(cache=True, parallel=True)
def equation_of_state(density, n, rest_density, stiffness, tait, clamp_negative, out, scaled):
    """p = B ((rho/rho0)^7 - 1) (Tait, Becker & Teschner 2007 eq. 6) or the report's linear
    p = B (rho/rho0 - 1) = k (rho - rho0) with k = B / rho0 (its Fig. 4). B is ``stiffness`` [Pa].

    Negative pressure is clamped to 0 by default: summation density is deficient at a free surface,
    so there p < 0 would act as an artificial tension that pulls surface and spray particles into
    clumps (the tensile instability); clamping keeps free jets and splashes free, at the price of no
    cohesion.

    ``scaled`` gets p / rho^2, the per-particle factor of the pressure force (computed here, in the
    same pass, rather than in a loop of its own: each parallel loop costs a wake-up of the workers).
    """
    if n < LIGHT_PARALLEL_MIN:
        for i in range(n):
            _state_row(density, i, rest_density, stiffness, tait, clamp_negative, out, scaled)
    else:
        for i in prange(n):
            _state_row(density, i, rest_density, stiffness, tait, clamp_negative, out, scaled)


@njit(cache=True, inline="always")
def _state_row(density, i, rest_density, stiffness, tait, clamp_negative, out, scaled):
    ratio = density[i] / rest_density
    if tait:
        p = stiffness * (ratio ** TAIT_EXPONENT - 1.0)
    else:
        p = stiffness * (ratio - 1.0)
    if clamp_negative and p < 0.0:
        p = 0.0
    out[i] = p
    scaled[i] = p / (density[i] * density[i])


@njit(cache=True, fastmath=FASTMATH, inline="always")
def _pressure_terms(i, pos, vel, mass, density, pressure, nbr, nbr_count, h, kind, bpos, bpsi, wnbr, wnbr_count,
                    gx, gy, gz, scaled, viscous):
    """Particle i's pressure acceleration and, where ``viscous`` (a constant at each call site, so the
    compiler drops the unused branch), its velocity Laplacian, in one walk of its rows:

    a_i = -sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W_ij   (Monaghan 1992 eq. 3.3)
          -sum_b psi_b (p_i + p_b)/rho_i^2 grad W_ib        (Akinci et al. 2012 eq. 10, mirrored)
    L_i = sum_j m_j / rho_j (v_j - v_i) lap W_ij            (the Laplacian of effects.Viscosity)

    with the wall pressure extrapolated hydrostatically from the fluid particle,
    p_b = max(p_i + rho_i g.(x_b - x_i), 0) (the pairwise form of Adami et al. 2012 eq. 27). With the
    plain mirror p_b = p_i the bottom layer of resting water gets half the support it needs (the
    pressure it sees below is not higher than its own) and a column at rest sags and rings.
    ``scaled`` holds p_j / rho_j^2 (``equation_of_state`` fills it), once per particle instead of once
    per pair."""
    xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
    ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
    inv_rho2 = 1.0 / (density[i] * density[i])
    pi_term = pressure[i] * inv_rho2
    ax = 0.0
    ay = 0.0
    az = 0.0
    lx = 0.0
    ly = 0.0
    lz = 0.0
    for k in range(nbr_count[i]):
        j = slot(nbr[i, k])
        d0 = xi - pos[j, 0]
        d1 = yi - pos[j, 1]
        d2 = zi - pos[j, 2]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        mj = mass[j]
        f = mj * (pi_term + scaled[j]) * kernel_grad_factor(r, h, kind)
        ax -= f * d0
        ay -= f * d1
        az -= f * d2
        if viscous:
            g = viscosity_weight(mj, density[j], r, h)
            lx += g * (vel[j, 0] - ui)
            ly += g * (vel[j, 1] - vi)
            lz += g * (vel[j, 2] - wi)
    if pressure[i] > 0.0:
        for k in range(wnbr_count[i]):
            j = slot(wnbr[i, k])
            d0 = xi - bpos[j, 0]
            d1 = yi - bpos[j, 1]
            d2 = zi - bpos[j, 2]
            r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            pb = max(pressure[i] - density[i] * (gx * d0 + gy * d1 + gz * d2), 0.0)
            f = bpsi[j] * (pressure[i] + pb) * inv_rho2 * kernel_grad_factor(r, h, kind)
            ax -= f * d0
            ay -= f * d1
            az -= f * d2
    return ax, ay, az, lx, ly, lz


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def pressure_acceleration(pos, mass, density, pressure, n, nbr, nbr_count, h, kind,
                          bpos, bpsi, wnbr, wnbr_count, gx, gy, gz, acc, scaled):
    """acc[i] += the pressure acceleration of ``_pressure_terms`` (no velocities: ``pos`` stands in for
    them, unread)."""
    for i in prange(n):
        ax, ay, az, _, _, _ = _pressure_terms(i, pos, pos, mass, density, pressure, nbr, nbr_count, h, kind, bpos,
                                              bpsi, wnbr, wnbr_count, gx, gy, gz, scaled, False)
        acc[i, 0] += ax
        acc[i, 1] += ay
        acc[i, 2] += az


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def pressure_viscosity_acceleration(pos, vel, mass, density, pressure, n, nbr, nbr_count, h, kind, nu,
                                    bpos, bpsi, wnbr, wnbr_count, gx, gy, gz, acc, scaled):
    """acc[i] += the pressure acceleration + nu x the velocity Laplacian of ``_pressure_terms``: the
    Laplacian viscosity (effects.Viscosity, kinematic viscosity ``nu`` [m^2/s]) in the pressure pass's
    walk of the rows. Two passes gathered the neighbours' positions twice: on the peer dam break the two
    took 13.5-15.7 ms a step where this one takes 10.5-13.3 (2 threads; ``docs/experiments/
    fused_forces.py``, docs/speed.md, *Twentieth session*)."""
    for i in prange(n):
        ax, ay, az, lx, ly, lz = _pressure_terms(i, pos, vel, mass, density, pressure, nbr, nbr_count, h, kind, bpos,
                                                 bpsi, wnbr, wnbr_count, gx, gy, gz, scaled, True)
        acc[i, 0] += ax + nu * lx
        acc[i, 1] += ay + nu * ly
        acc[i, 2] += az + nu * lz


class WCSPH(PressureSolver):
    """Equation of state + symmetric pressure force, one pass per step."""

    name = "wcsph"
    #: the Laplacian viscosity, added in the pressure pass (``pressure_viscosity_acceleration``)
    ABSORBS = (Viscosity,)
    SETTINGS = (
        Setting("fluid.stiffness", "float", 50000.0, "equation-of-state stiffness B", unit="Pa",
                minimum=1.0, maximum=1e9),
        Setting("fluid.eos", "str", "tait", "equation of state: Tait (gamma = 7) or the report's linear",
                choices=("tait", "linear")),
        Setting("fluid.clamp_negative_pressure", "bool", True,
                "clamp negative pressure to 0 (no artificial surface tension)"),
    )

    def __init__(self, sim):
        super().__init__(sim)
        self._scaled = np.zeros(0)

    def sound_speed(self) -> float:
        """c = sqrt(dp/drho at rho0): sqrt(7 B / rho0) for Tait, sqrt(B / rho0) for linear."""
        v = self.sim.values
        factor = TAIT_EXPONENT if v["fluid.eos"] == "tait" else 1.0
        return math.sqrt(factor * v["fluid.stiffness"] / v["fluid.rest_density"])

    def pressure_acceleration(self) -> None:
        sim = self.sim
        st = sim.pool
        v = sim.values
        n = st.n
        a = st.arrays
        scaled = self._scratch()
        equation_of_state(a["density"], n, v["fluid.rest_density"], v["fluid.stiffness"],
                          v["fluid.eos"] == "tait", v["fluid.clamp_negative_pressure"], a["pressure"], scaled)
        nl, b = sim.neighbours, sim.walls
        g = v.get("gravity", (0.0, 0.0, 0.0))
        nu = Viscosity.absorbed_nu(sim)
        if nu > 0.0:
            pressure_viscosity_acceleration(a["position"], a["velocity"], a["mass"], a["density"], a["pressure"], n,
                                            nl.nbr, nl.count, sim.support, sim.kernel, nu, b.position, b.psi,
                                            nl.wall_nbr, nl.wall_count, g[0], g[1], g[2], a["acceleration"], scaled)
            sim.count(Viscosity.name)
        else:
            pressure_acceleration(a["position"], a["mass"], a["density"], a["pressure"], n, nl.nbr, nl.count,
                                  sim.support, sim.kernel, b.position, b.psi, nl.wall_nbr, nl.wall_count,
                                  g[0], g[1], g[2], a["acceleration"], scaled)
        sim.count("pressure")
        self.iterations = 1

    def _scratch(self) -> np.ndarray:
        """A per-particle scratch array the size of the pool (reallocated only when the pool grows)."""
        if self._scaled.shape[0] < self.sim.pool.capacity:
            self._scaled = np.zeros(self.sim.pool.capacity)
        return self._scaled
