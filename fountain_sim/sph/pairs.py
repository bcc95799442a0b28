"""Per-pair kernel gradients of one step, computed once after the density pass.

Positions do not move between the density pass and integration, so a solver that walks the neighbour
rows many times per step (DFSPH's Jacobi sweeps) can read V_j grad W_ij from memory instead of
recomputing x_i - x_j, a square root and the kernel per pair and sweep (SPlisHSPlasH's
``precomputeValues`` does the same). The arrays are laid out like the neighbour rows of ``density.py``
(``nbr[i, :count[i]]``, ``wall_nbr[i, :wall_count[i]]``), one row per particle, each component a
contiguous run of the row (``fluid[i, c, k]``), so a sweep streams them. The rows are only as wide as
the fullest row so far (about 30-40 here against the lists' 62 slots): a sweep then reads dense memory
(measured 10-20 % faster per sweep than the lists' width on the 32k dam break).

A step's first sweeps read the rows from memory, at about half the speed of the later ones (about
20 MB of rows on the 32k dam break with 16 bytes a pair, more than the caches keep from the density
pass to the solves), and so the fluid rows hold 8 bytes a pair: the neighbour as its offset in the
sorted order and the gradient in 16-bit fixed point, one unit per step (the peer dam break's
divergence solve about 20 % faster per step than with int32 indices and float32 gradients;
docs/speed.md, ninth session):

    index[i, k]    = j - i,  j = nbr[i, k]   (int16; int32 for a step where a pair lies further apart)
    fluid[i, :, k] = round(V_j grad_i W(x_i - x_j) / unit),   V_j = m_j / rho0               [unit]
    unit           = max_j V_j max_r |dW/dr| / FIXED_MAX   [1/m]: the largest gradient maps to FIXED_MAX,
                     so an entry is off by at most unit / 2 (1.5e-5 of the largest)
    wall[i, :, k]  = V_b grad_i W(x_i - x_b),   V_b = psi_b / rho0      (b = wall_nbr[i, k]) [1/m] (float32)
    wall_up[i, k]  = g.(x_b - x_i)  [m^2/s^2]: the hydrostatic rise of pressure / rho0 from particle i
                     to wall particle b (the wall extrapolation of Adami et al. 2012, eq. 27)

Rounding to nearest is odd (round(-x) = -round(x)), so the two entries of a pair of equal volumes
stay exact opposites and the sweeps keep conserving momentum pair by pair. Per particle the sums the
solvers need without walking the rows again:

    fluid_sum_i = sum_j V_j grad W_ij,  fluid_sq_i = sum_j |V_j grad W_ij|^2,  wall_sum_i = sum_b wall_ib,
    wall_up_sum_i = sum_b wall_up_ib wall_ib,  wall_up_min_i = min_b wall_up_ib (``NO_WALL`` without walls).

The sums are of the unrounded float64 values.

The fixed point is an accuracy knob (``dfsph.pair_rows``, ``ENTRY_TYPES``): ``float32`` or ``float64``
rows hold V_j grad W_ij itself (unit 1, no rounding; ``float64`` makes the wall rows float64 too), so
the accuracy sweep can price what the 16-bit entries cost against exact ones.

The fill is compiled with ``kernels.FASTMATH`` (reassociation only: vectorised sums).
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange, types
from numba.extending import overload

from .effects import viscosity_weight
from .kernels import FASTMATH, kernel_grad_factor, kernel_gradients, slot

#: wall_up_min of a particle without wall neighbours [m^2/s^2] (finite, any lift keeps it positive)
NO_WALL = 1.0e30
#: the fixed-point value of the largest possible gradient entry
FIXED_MAX = 32767
#: the entry types of the fluid rows (``dfsph.pair_rows``): 16-bit fixed point (the default), or the value
#: itself in float32 or float64
ENTRY_TYPES = {"fixed16": np.int16, "float32": np.float32, "float64": np.float64}
#: the entry type the rows have unless asked otherwise (``dfsph.pair_rows``' default)
DEFAULT_ENTRIES = "fixed16"
#: the largest offset j - i the narrow index holds
NARROW_REACH = 32767
#: blocks of particles whose farthest offsets are found apart, then in block order
_REACH_BLOCKS = 256


def gradient_bound(h: float, kind: int) -> float:
    """max over r of |dW/dr| [1/m^4] for support h: the kernel's steepest slope, sampled finely and
    raised 1 % (the fill clamps to FIXED_MAX anyway)."""
    d = np.zeros((20000, 3))
    d[:, 0] = np.linspace(0.0, h, 20001)[1:]
    return 1.01 * float(np.abs(kernel_gradients(d, h, kind)[:, 0]).max())


def _entry(x, rows):
    """The entry of ``rows`` that holds x [unit]: for integer rows x rounded to the nearest integer (odd:
    -x gives the opposite) and clamped to +-FIXED_MAX, for float rows x itself (chosen when compiled)."""


@overload(_entry, inline="always")
def _entry_for(x, rows):
    if isinstance(rows.dtype, types.Integer):
        return lambda x, rows: min(max(np.rint(x), -FIXED_MAX), FIXED_MAX)
    return lambda x, rows: x


def _store_weight(viscous, i, k, mass_j, density_j, r, h):
    """viscous[i, k] = ``effects.viscosity_weight`` of the pair, or nothing where ``viscous`` is None
    (chosen when compiled: a scene without viscosity fills as before)."""


@overload(_store_weight, inline="always")
def _store_weight_for(viscous, i, k, mass_j, density_j, r, h):
    if isinstance(viscous, types.NoneType):
        return lambda viscous, i, k, mass_j, density_j, r, h: None

    def store(viscous, i, k, mass_j, density_j, r, h):
        viscous[i, k] = viscosity_weight(mass_j, density_j, r, h)
    return store


@njit(cache=True, parallel=True, fastmath=FASTMATH)
def _fill(pos, mass, density, n, nbr, count, h, kind, bpos, bpsi, wnbr, wcount, rho0, g0, g1, g2, unit,
          index, fluid, fluid_sum, fluid_sq, wall, wall_up, wall_sum, wall_up_sum, wall_up_min, viscous):
    """Fill the rows (module docstring), and ``viscous`` (the viscosity's weights, or None); returns the
    largest |j - i| (an index too narrow for it wrapped)."""
    inv_rho0 = 1.0 / rho0
    inv_unit = 1.0 / unit
    blocks = min(_REACH_BLOCKS, max(n, 1))
    size = (n + blocks - 1) // blocks
    farthest = np.zeros(blocks, dtype=np.int64)
    for b in prange(blocks):
        far = 0
        for i in range(b * size, min(n, (b + 1) * size)):
            far = max(far, _fill_row(i, pos, mass, density, nbr, count, h, kind, bpos, bpsi, wnbr, wcount, inv_rho0,
                                     g0, g1, g2, inv_unit, index, fluid, fluid_sum, fluid_sq, wall, wall_up, wall_sum,
                                     wall_up_sum, wall_up_min, viscous))
        farthest[b] = far
    return farthest.max()


@njit(cache=True, inline="always", fastmath=FASTMATH)
def _fill_row(i, pos, mass, density, nbr, count, h, kind, bpos, bpsi, wnbr, wcount, inv_rho0, g0, g1, g2, inv_unit,
              index, fluid, fluid_sum, fluid_sq, wall, wall_up, wall_sum, wall_up_sum, wall_up_min, viscous):
    """Particle i's rows and sums; returns its largest |j - i|."""
    far = 0
    xi, yi, zi = pos[i, 0], pos[i, 1], pos[i, 2]
    sx = 0.0
    sy = 0.0
    sz = 0.0
    sq = 0.0
    for k in range(count[i]):
        j = nbr[i, k]
        index[i, k] = j - i
        far = max(far, abs(j - i))
        u = slot(j)
        d0 = xi - pos[u, 0]
        d1 = yi - pos[u, 1]
        d2 = zi - pos[u, 2]
        r = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        f = mass[u] * inv_rho0 * kernel_grad_factor(r, h, kind)
        _store_weight(viscous, i, k, mass[u], density[u], r, h)
        a0, a1, a2 = f * d0, f * d1, f * d2
        fluid[i, 0, k] = _entry(a0 * inv_unit, fluid)
        fluid[i, 1, k] = _entry(a1 * inv_unit, fluid)
        fluid[i, 2, k] = _entry(a2 * inv_unit, fluid)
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
        j = slot(wnbr[i, k])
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
    return far


class PairCache:
    """The per-pair gradient rows of the current step (see the module docstring): ``index`` offsets
    (int16, or int32 while a pair lies further apart), ``fluid`` in units of ``unit`` [1/m] (int16 for
    ``fixed16``, the default; float32 or float64 with unit 1), the wall rows float32 (float64 with
    ``float64``), the per-particle sums float64."""

    def __init__(self):
        self.unit = 1.0
        #: the largest |j - i| of the last fill
        self.farthest = 0
        #: the fluid rows' entry type, a key of ENTRY_TYPES
        self.entries = DEFAULT_ENTRIES
        self._bound = (None, 0.0)
        self._alloc(0, 0, 0, np.int16)

    def _alloc(self, capacity: int, width: int, wall_width: int, index_dtype) -> None:
        self.shape = (capacity, width, wall_width)
        wall_type = np.float64 if self.entries == "float64" else np.float32
        self.index = np.zeros((capacity, width), dtype=index_dtype)
        self.fluid = np.zeros((capacity, 3, width), dtype=ENTRY_TYPES[self.entries])
        self.wall = np.zeros((capacity, 3, wall_width), dtype=wall_type)
        self.wall_up = np.zeros((capacity, wall_width), dtype=wall_type)
        self.fluid_sum = np.zeros((capacity, 3))
        self.fluid_sq = np.zeros(capacity)
        self.wall_sum = np.zeros((capacity, 3))
        self.wall_up_sum = np.zeros((capacity, 3))
        self.wall_up_min = np.zeros(capacity)
        #: the viscosity's weights per fluid pair (``effects.viscosity_weight``) [1/m^2], float32, where a fill
        #: was asked for them (``update(viscous=True)``); else None
        self.viscous = None

    def gradients(self, i: int, count: int) -> np.ndarray:
        """The first ``count`` entries of particle i's fluid row as V_j grad W_ij [1/m], (count, 3)."""
        return self.fluid[i, :, :count].T.astype(np.float64) * self.unit

    def update(self, sim, entries: str = DEFAULT_ENTRIES, viscous: bool = False) -> None:
        """Fill the rows of the ``sim.pool.n`` alive particles from ``sim.neighbours`` (after
        ``sim.compute_density()``); V = m / rho0 with the current ``fluid.rest_density``; ``entries``
        (a key of ENTRY_TYPES) the fluid rows' type; ``viscous``: fill ``self.viscous`` too (else it is
        None). The rows widen (never narrow) to the fullest row of this step; the index widens to int32
        for a step whose farthest pair does not fit int16 (filled again) and narrows back when it fits."""
        nl, a, b, n = sim.neighbours, sim.pool.arrays, sim.walls, sim.pool.n
        rho0 = sim.values["fluid.rest_density"]
        if np.issubdtype(ENTRY_TYPES[entries], np.integer):  # fixed point: one unit for this step
            key = (sim.support, sim.kernel)
            if self._bound[0] != key:
                self._bound = (key, gradient_bound(*key))
            volume = float(a["mass"][:n].max()) / rho0 if n else 1.0
            self.unit = max(volume * self._bound[1], 1e-300) / FIXED_MAX
        else:
            self.unit = 1.0
        shape = (max(nl.nbr.shape[0], self.shape[0]), max(nl.fullest, self.shape[1]),
                 max(nl.fullest_wall, self.shape[2]))
        narrow = self.farthest <= NARROW_REACH
        if shape != self.shape or entries != self.entries:  # wider rows, or another entry type (a live change)
            self.entries = entries
            self._alloc(*shape, np.int16 if narrow else np.int32)
        elif narrow != (self.index.dtype == np.int16):
            self.index = np.zeros(self.index.shape, dtype=np.int16 if narrow else np.int32)
        if not viscous:
            self.viscous = None
        elif self.viscous is None or self.viscous.shape != self.index.shape:
            self.viscous = np.zeros(self.index.shape, dtype=np.float32)
        g = sim.values.get("gravity", (0.0, 0.0, 0.0))
        while True:
            self.farthest = _fill(a["position"], a["mass"], a["density"], n, nl.nbr, nl.count, sim.support,
                                  sim.kernel, b.position, b.psi, nl.wall_nbr, nl.wall_count, rho0, g[0], g[1], g[2],
                                  self.unit, self.index, self.fluid, self.fluid_sum, self.fluid_sq, self.wall,
                                  self.wall_up, self.wall_sum, self.wall_up_sum, self.wall_up_min, self.viscous)
            if self.farthest <= NARROW_REACH or self.index.dtype == np.int32:
                break
            self.index = np.zeros(self.index.shape, dtype=np.int32)  # this step's rows wrapped: fill them again
