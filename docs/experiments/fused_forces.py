"""WCSPH's viscosity and pressure passes on the peer dam break's WCSPH state (docs/speed.md, *Twentieth
session*): ``apart``, the viscosity effect's pass then the pressure pass (as the engine ran them before);
``fused``, the two in one walk of the lists (``wcsph.pressure_viscosity_acceleration``, as it runs them
now); ``branched``, one kernel for both with the viscosity term behind a run-time test in the pair loop
(``nu=0``: without it); ``pressure``, the pressure pass alone (``wcsph.pressure_acceleration``, on the
inline helper both kernels share), and ``pressure before``, the same pass written out as it was.

    python docs/experiments/fused_forces.py [--threads 2] [--seconds 0.3] [--repeats 200] [--rounds 3]

Prints per round the best and median of ``--repeats`` calls of each, and the largest difference of
the accelerations the two give.
"""
from __future__ import annotations

import argparse
import math
import time

import numba
import numpy as np
from numba import njit, prange

from fountain_sim.sph.kernels import FASTMATH, kernel_grad_factor, viscosity_laplacian


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def pressure_before(pos, mass, density, pressure, n, nbr, nbr_count, h, kind,
                    bpos, bpsi, wnbr, wnbr_count, gx, gy, gz, acc, scaled):
    """The engine's pressure pass before the twentieth session, written out (no inline helper):
    a_i -= sum_j m_j (p_i/rho_i^2 + p_j/rho_j^2) grad W_ij   (Monaghan 1992 eq. 3.3)
             + sum_b psi_b (p_i + p_b)/rho_i^2 grad W_ib        (Akinci et al. 2012 eq. 10, mirrored)

    with the wall pressure extrapolated hydrostatically from the fluid particle,
    p_b = max(p_i + rho_i g.(x_b - x_i), 0) (the pairwise form of Adami et al. 2012 eq. 27). With the
    plain mirror p_b = p_i the bottom layer of resting water gets half the support it needs (the
    pressure it sees below is not higher than its own) and a column at rest sags and rings.
    ``scaled`` holds p_j / rho_j^2 (``equation_of_state`` fills it), once per particle instead of once
    per pair.
    """
    for i in prange(n):
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        inv_rho2 = 1.0 / (density[i] * density[i])
        pi_term = pressure[i] * inv_rho2
        ax = 0.0
        ay = 0.0
        az = 0.0
        for k in range(nbr_count[i]):
            j = nbr[i, k]
            d0 = xi - pos[j, 0]
            d1 = yi - pos[j, 1]
            d2 = zi - pos[j, 2]
            r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            f = mass[j] * (pi_term + scaled[j]) * kernel_grad_factor(r, h, kind)
            ax -= f * d0
            ay -= f * d1
            az -= f * d2
        if pressure[i] > 0.0:
            for k in range(wnbr_count[i]):
                j = wnbr[i, k]
                d0 = xi - bpos[j, 0]
                d1 = yi - bpos[j, 1]
                d2 = zi - bpos[j, 2]
                r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                pb = max(pressure[i] - density[i] * (gx * d0 + gy * d1 + gz * d2), 0.0)
                f = bpsi[j] * (pressure[i] + pb) * inv_rho2 * kernel_grad_factor(r, h, kind)
                ax -= f * d0
                ay -= f * d1
                az -= f * d2
        acc[i, 0] += ax
        acc[i, 1] += ay
        acc[i, 2] += az


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def branched(pos, vel, mass, density, pressure, n, nbr, nbr_count, h, kind, nu,
             bpos, bpsi, wnbr, wnbr_count, gx, gy, gz, acc, scaled):
    """``fused`` with the viscosity term behind ``if nu > 0`` in the pair loop: one kernel for both
    cases, if the compiler takes the test out of the loop."""
    viscous = nu > 0.0
    for i in prange(n):
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        ui, vi, wi = vel[i, 0], vel[i, 1], vel[i, 2]
        inv_rho2 = 1.0 / (density[i] * density[i])
        pi_term = pressure[i] * inv_rho2
        ax = 0.0
        ay = 0.0
        az = 0.0
        bx = 0.0
        by = 0.0
        bz = 0.0
        for k in range(nbr_count[i]):
            j = nbr[i, k]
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
                g = mj / density[j] * viscosity_laplacian(r, h)
                bx += g * (vel[j, 0] - ui)
                by += g * (vel[j, 1] - vi)
                bz += g * (vel[j, 2] - wi)
        if pressure[i] > 0.0:
            for k in range(wnbr_count[i]):
                j = wnbr[i, k]
                d0 = xi - bpos[j, 0]
                d1 = yi - bpos[j, 1]
                d2 = zi - bpos[j, 2]
                r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
                pb = max(pressure[i] - density[i] * (gx * d0 + gy * d1 + gz * d2), 0.0)
                f = bpsi[j] * (pressure[i] + pb) * inv_rho2 * kernel_grad_factor(r, h, kind)
                ax -= f * d0
                ay -= f * d1
                az -= f * d2
        acc[i, 0] += ax + nu * bx
        acc[i, 1] += ay + nu * by
        acc[i, 2] += az + nu * bz


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=0.3)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    numba.set_num_threads(args.threads)
    from fountain_sim.bench import peers
    from fountain_sim.sph import Simulation
    from fountain_sim.sph.effects import _laplacian_viscosity
    from fountain_sim.sph.solvers.wcsph import (equation_of_state, pressure_acceleration,
                                                pressure_viscosity_acceleration)

    sim = Simulation(peers.case_scene("wcsph"))
    while sim.time < args.seconds:
        sim.step()
    sim.update_neighbours()
    sim.compute_density()
    a, nl, b, v = sim.pool.arrays, sim.neighbours, sim.walls, sim.values
    n = sim.pool.n
    nu = v["fluid.viscosity"]
    g = v["gravity"]
    scaled = np.zeros(n)
    equation_of_state(a["density"], n, v["fluid.rest_density"], v["fluid.stiffness"], True, True, a["pressure"],
                      scaled)
    acc_a = np.zeros((n, 3))
    acc_b = np.zeros((n, 3))

    def apart():
        _laplacian_viscosity(a["position"], a["velocity"], a["mass"], a["density"], n, nl.nbr, nl.count,
                             sim.support, nu, acc_a)
        pressure_acceleration(a["position"], a["mass"], a["density"], a["pressure"], n, nl.nbr, nl.count,
                              sim.support, sim.kernel, b.position, b.psi, nl.wall_nbr, nl.wall_count,
                              g[0], g[1], g[2], acc_a, scaled)

    def together():
        pressure_viscosity_acceleration(a["position"], a["velocity"], a["mass"], a["density"], a["pressure"], n,
                                        nl.nbr, nl.count, sim.support, sim.kernel, nu, b.position, b.psi,
                                        nl.wall_nbr, nl.wall_count, g[0], g[1], g[2], acc_b, scaled)

    def plain():
        pressure_acceleration(a["position"], a["mass"], a["density"], a["pressure"], n, nl.nbr, nl.count,
                              sim.support, sim.kernel, b.position, b.psi, nl.wall_nbr, nl.wall_count,
                              g[0], g[1], g[2], acc_a, scaled)

    def before():
        pressure_before(a["position"], a["mass"], a["density"], a["pressure"], n, nl.nbr, nl.count,
                        sim.support, sim.kernel, b.position, b.psi, nl.wall_nbr, nl.wall_count,
                        g[0], g[1], g[2], acc_a, scaled)

    def one(viscosity):
        def call():
            branched(a["position"], a["velocity"], a["mass"], a["density"], a["pressure"], n, nl.nbr, nl.count,
                     sim.support, sim.kernel, viscosity, b.position, b.psi, nl.wall_nbr, nl.wall_count, g[0], g[1],
                     g[2], acc_b, scaled)
        return call

    acc_a[:] = 0.0
    acc_b[:] = 0.0
    apart()
    together()
    scale = np.abs(acc_a).max()
    print(f"{n} particles at t = {sim.time:.3f} s, {args.threads} threads; max |a| {scale:.4g} m/s^2, "
          f"largest difference {np.abs(acc_a - acc_b).max():.3g} m/s^2")
    for rnd in range(args.rounds):
        line = []
        for name, fn in (("apart", apart), ("fused", together), ("branched", one(nu)), ("pressure", plain),
                         ("pressure before", before), ("branched nu=0", one(0.0))):
            t = []
            for _ in range(args.repeats):
                t0 = time.perf_counter()
                fn()
                t.append(time.perf_counter() - t0)
            t = np.array(t) * 1e3
            line.append(f"{name} best {t.min():.3f} median {np.median(t):.3f} ms")
        print(f"round {rnd + 1}: " + "; ".join(line))


if __name__ == "__main__":
    main()
