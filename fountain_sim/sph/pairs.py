"""Per-pair kernel gradients of one step, computed once after the density pass.

Positions do not move between the density pass and integration, so a solver that walks the neighbour
rows many times per step (DFSPH's Jacobi sweeps) can read V_j grad W_ij from memory instead of
recomputing x_i - x_j, a square root and the kernel per pair and sweep (SPlisHSPlasH's
``precomputeValues`` does the same). The arrays are laid out like the neighbour rows of ``density.py``
(``nbr[i, :count[i]]``, ``wall_nbr[i, :wall_count[i]]``), one row per particle, each component a
contiguous run of the row (``fluid[i, c, k]``), so a sweep streams them. The rows are only as wide as
the fullest row so far (about 30 here against the lists' 62 slots) and the fluid rows carry their own
copy of the indices: a sweep then reads dense memory (measured 10-20 % faster per sweep than the
lists' width on the 32k dam break).

    index[i, k]    = nbr[i, k] = j
    fluid[i, :, k] = V_j grad_i W(x_i - x_j),   V_j = m_j / rho0                             [1/m]
    wall[i, :, k]  = V_b grad_i W(x_i - x_b),   V_b = psi_b / rho0      (b = wall_nbr[i, k]) [1/m]
    wall_up[i, k]  = g.(x_b - x_i)  [m^2/s^2]: the hydrostatic rise of pressure / rho0 from particle i
                     to wall particle b (the wall extrapolation of Adami et al. 2012, eq. 27)

and per particle the sums the solvers need without walking the rows again:

    fluid_sum_i = sum_j fluid_ij,  fluid_sq_i = sum_j |fluid_ij|^2,  wall_sum_i = sum_b wall_ib,
    wall_up_sum_i = sum_b wall_up_ib wall_ib,  wall_up_min_i = min_b wall_up_ib (``NO_WALL`` without walls).

The sums are of the unrounded float64 values (float32 storage differs from them by its rounding,
about 1e-7 relative).

The fill is compiled with ``kernels.FASTMATH`` (reassociation only: vectorised sums).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .kernels import FASTMATH, kernel_grad_factor

#: wall_up_min of a particle without wall neighbours [m^2/s^2] (finite, any lift keeps it positive)
NO_WALL = 1.0e30


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _fill(pos, mass, n, nbr, count, h, kind, bpos, bpsi, wnbr, wcount, rho0, g0, g1, g2,
          index, fluid, fluid_sum, fluid_sq, wall, wall_up, wall_sum, wall_up_sum, wall_up_min):
    inv_rho0 = 1.0 / rho0
    for i in prange(n):
        xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
        sx = 0.0
        sy = 0.0
        sz = 0.0
        sq = 0.0
        for k in range(count[i]):
            j = nbr[i, k]
            index[i, k] = j
            d0 = xi - pos[j, 0]
            d1 = yi - pos[j, 1]
            d2 = zi - pos[j, 2]
            f = mass[j] * inv_rho0 * kernel_grad_factor(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h, kind)
            a0, a1, a2 = f * d0, f * d1, f * d2
            fluid[i, 0, k] = a0
            fluid[i, 1, k] = a1
            fluid[i, 2, k] = a2
            sx += a0
            sy += a1
            sz += a2
            sq += a0 * a0 + a1 * a1 + a2 * a2
        fluid_sum[i, 0] = sx
        fluid_sum[i, 1] = sy
        fluid_sum[i, 2] = sz
        fluid_sq[i] = sq
        wx = 0.0
        wy = 0.0
        wz = 0.0
        ux = 0.0
        uy = 0.0
        uz = 0.0
        low = NO_WALL
        for k in range(wcount[i]):
            j = wnbr[i, k]
            d0 = xi - bpos[j, 0]
            d1 = yi - bpos[j, 1]
            d2 = zi - bpos[j, 2]
            f = bpsi[j] * inv_rho0 * kernel_grad_factor(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h, kind)
            a0, a1, a2, up = f * d0, f * d1, f * d2, -(g0 * d0 + g1 * d1 + g2 * d2)
            wall[i, 0, k] = a0
            wall[i, 1, k] = a1
            wall[i, 2, k] = a2
            wall_up[i, k] = up
            wx += a0
            wy += a1
            wz += a2
            ux += up * a0
            uy += up * a1
            uz += up * a2
            low = min(low, up)
        wall_sum[i, 0] = wx
        wall_sum[i, 1] = wy
        wall_sum[i, 2] = wz
        wall_up_sum[i, 0] = ux
        wall_up_sum[i, 1] = uy
        wall_up_sum[i, 2] = uz
        wall_up_min[i] = low


class PairCache:
    """The per-pair gradient rows of the current step (see the module docstring); ``dtype`` of the
    per-pair arrays: float32 halves the memory a sweep streams, the per-particle sums stay float64."""

    def __init__(self, dtype=np.float32):
        self.dtype = np.dtype(dtype)
        self._alloc(0, 0, 0)

    def _alloc(self, capacity: int, width: int, wall_width: int) -> None:
        self.shape = (capacity, width, wall_width)
        self.index = np.zeros((capacity, width), dtype=np.int32)
        self.fluid = np.zeros((capacity, 3, width), dtype=self.dtype)
        self.wall = np.zeros((capacity, 3, wall_width), dtype=self.dtype)
        self.wall_up = np.zeros((capacity, wall_width), dtype=self.dtype)
        self.fluid_sum = np.zeros((capacity, 3))
        self.fluid_sq = np.zeros(capacity)
        self.wall_sum = np.zeros((capacity, 3))
        self.wall_up_sum = np.zeros((capacity, 3))
        self.wall_up_min = np.zeros(capacity)

    def update(self, sim) -> None:
        """Fill the rows of the ``sim.pool.n`` alive particles from ``sim.neighbours`` (after
        ``sim.compute_density()``); V = m / rho0 with the current ``fluid.rest_density``. The rows
        widen (never narrow) to the fullest row of this step."""
        nl, a, b, n = sim.neighbours, sim.pool.arrays, sim.walls, sim.pool.n
        shape = (max(nl.nbr.shape[0], self.shape[0]), max(nl.fullest, self.shape[1]),
                 max(nl.fullest_wall, self.shape[2]))
        if shape != self.shape:
            self._alloc(*shape)
        g = sim.values.get("gravity", (0.0, 0.0, 0.0))
        _fill(a["position"], a["mass"], n, nl.nbr, nl.count, sim.support, sim.kernel, b.position, b.psi,
              nl.wall_nbr, nl.wall_count, sim.values["fluid.rest_density"], g[0], g[1], g[2], self.index,
              self.fluid, self.fluid_sum, self.fluid_sq, self.wall, self.wall_up, self.wall_sum, self.wall_up_sum,
              self.wall_up_min)
