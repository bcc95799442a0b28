"""SPH smoothing kernels in 3D, with compact support radius ``h`` [m] (W = 0 for r >= h).

``h`` here is the *support radius* (as in SPlisHSPlasH), not the smoothing length; with
``fluid.support_factor = 2`` it is two particle spacings (about 30 neighbours).

Kernels are selected by an integer code so one compiled neighbour loop serves both
(``CUBIC`` or ``WENDLAND``); the branch is uniform across a loop and costs nothing measurable.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

#: LLVM fast-math flags of the per-pair loops (density, forces, pair cache, DFSPH sweeps): reassociation
#: and contraction only, so LLVM vectorises their sums (measured 3x on the pair-cache fill, 1.5x on a
#: Jacobi sweep); no finite-math flags, so inf and NaN still behave
FASTMATH = {"reassoc", "contract", "nsz", "arcp"}


@njit(cache=True, inline="always")
def slot(j):
    """j as an unsigned array index, for a neighbour index read from memory (a list, a row's offset):
    numba then indexes without its negative-index wraparound, the sign test, mask and add it puts
    before every load through a signed index (LLVM drops them only where it can prove the index
    non-negative, as for a loop's own counter). The DFSPH error pass took 9-17 % less time with it,
    the peer dam break's DFSPH second 11-22 % (docs/speed.md, *Twenty-first session*). Only for an
    index known to be >= 0: a negative one reads out of bounds instead of wrapping to the array's end."""
    return np.uint64(j)


#: the fewest elements a light loop (a few loads and stores per particle: the integration, the
#: clamps, the grid's cell sort and the reorder's gathers, the solves' set-up) runs in parallel for;
#: below it its kernel takes a serial branch. On numba's TBB layer a parallel loop costs microseconds
#: to start and join: ``fountain_bench loops``' loop that only stores (back to back from compiled
#: code) took 2.9 us at 1 thread, 5.5 at 2 and 0.4 serially at 2,000 elements, 4.4 / 7.4 / 1.7 at
#: 8,000, 6.6 / 8.4 / 4.1 at 20,000; called from Python each call also pays its dispatch. The
#: fountain's step runs about fifteen such loops; with the serial branches its step took 90-126 us
#: less at 2 threads and 142 us less at 1 (``docs/experiments/light_loops.py``; docs/speed.md,
#: *Twenty-third session*). 8,000 is where the grid stage, all light loops, became faster on 2 threads
#: than on 1 (the stage alone, 1 / 2 threads, on a sorted state, 2026-12-14: 1,840 particles 0.069 /
#: 0.105 ms, 3,296 0.096 / 0.140, 4,096 0.104 / 0.133, but 10,648 0.248 / 0.220 and 32,768 0.80 / 0.59).
LIGHT_PARALLEL_MIN = 8000

CUBIC = 0
WENDLAND = 1
KERNELS = {"cubic": CUBIC, "wendland": WENDLAND}


@njit(cache=True, inline="always")
def kernel_w(r, h, kind):
    """W(r, h) [1/m^3].

    cubic: Monaghan (1992) cubic B-spline, normalised for 3D with support h
    (Ihmsen et al. 2014 SPH Fluids in Computer Graphics, eq. 4 with h = 2 x smoothing length).
    wendland: Wendland C2 (Dehnen & Aly 2012, table 1), 21/(2 pi h^3) (1-q)^4 (1+4q).
    """
    q = r / h
    if q >= 1.0:
        return 0.0
    if kind == CUBIC:
        k = 8.0 / (math.pi * h * h * h)
        if q <= 0.5:
            return k * (6.0 * q * q * q - 6.0 * q * q + 1.0)
        t = 1.0 - q
        return k * 2.0 * t * t * t
    t = 1.0 - q
    return 21.0 / (2.0 * math.pi * h * h * h) * t * t * t * t * (1.0 + 4.0 * q)


@njit(cache=True, inline="always")
def kernel_grad_factor(r, h, kind):
    """(dW/dr) / r [1/m^5], so that grad_i W(x_i - x_j) = factor * (x_i - x_j).

    Dividing by r is exact at r -> 0 for both kernels (dW/dr ~ r near 0), and the factor
    is never evaluated at r = 0 by the callers (a particle is not its own neighbour there).
    """
    q = r / h
    if q >= 1.0 or r <= 0.0:
        return 0.0
    if kind == CUBIC:
        k = 48.0 / (math.pi * h * h * h)
        if q <= 0.5:
            dwdr = k * q * (3.0 * q - 2.0) / h
        else:
            t = 1.0 - q
            dwdr = -k * t * t / h
        return dwdr / r
    t = 1.0 - q
    dwdr = -21.0 / (2.0 * math.pi * h * h * h) * 20.0 * q * t * t * t / h
    return dwdr / r


@njit(cache=True, inline="always")
def viscosity_laplacian(r, h):
    """Laplacian of Mueller et al. (2003) viscosity kernel, 45/(pi h^6) (h - r) [1/m^5].

    The report's viscosity force (its Fig. 6) needs a kernel Laplacian; the cubic spline's
    changes sign inside the support, which makes that force pump energy. Mueller's kernel was
    designed for this term: its Laplacian is positive everywhere in the support.
    """
    if r >= h:
        return 0.0
    return 45.0 / (math.pi * h ** 6) * (h - r)


@njit(cache=True)
def kernel_values(r, h, kind):
    """W for an array of distances (tests, lattice sums); not used in the step."""
    out = np.empty(r.shape[0])
    for i in range(r.shape[0]):
        out[i] = kernel_w(r[i], h, kind)
    return out


@njit(cache=True)
def kernel_gradients(d, h, kind):
    """grad W for an (M, 3) array of offsets x_i - x_j (tests); not used in the step."""
    out = np.empty_like(d)
    for i in range(d.shape[0]):
        r = math.sqrt(d[i, 0] ** 2 + d[i, 1] ** 2 + d[i, 2] ** 2)
        f = kernel_grad_factor(r, h, kind)
        for a in range(3):
            out[i, a] = f * d[i, a]
    return out


def lattice_density_sum(spacing: float, h: float, kind: int) -> float:
    """Sum of W over a full cubic lattice of ``spacing`` around one site [1/m^3].

    Particle mass is set to rest_density / this sum, so a block at rest spacing starts at
    exactly the rest density instead of a few percent off (which would start it with a jolt).
    """
    n = int(math.ceil(h / spacing)) + 1
    ax = np.arange(-n, n + 1) * spacing
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z).ravel()
    return float(kernel_values(r, h, kind).sum())
