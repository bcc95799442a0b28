"""Kernel properties: normalisation, sign, symmetry, and gradients that match the kernel."""
import numpy as np
import pytest

from fountain_sim.sph.kernels import CUBIC, WENDLAND, kernel_gradients, kernel_values, lattice_density_sum

KINDS = [CUBIC, WENDLAND]
H = 0.04


@pytest.mark.parametrize("kind", KINDS)
def test_integral_is_one(kind):
    """int W dV = 1, by the midpoint rule on a grid of h/40 (error O(dx^2) ~ 1e-4 for these C1/C2 kernels)."""
    dx = H / 40
    ax = (np.arange(-40, 40) + 0.5) * dx
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z).ravel()
    assert kernel_values(r, H, kind).sum() * dx ** 3 == pytest.approx(1.0, abs=2e-3)


@pytest.mark.parametrize("kind", KINDS)
def test_nonnegative_compact_and_decreasing(kind):
    r = np.linspace(0.0, 1.5 * H, 3001)
    w = kernel_values(r, H, kind)
    assert np.all(w >= 0.0)
    assert np.all(w[r >= H] == 0.0)
    assert np.all(np.diff(w) <= 1e-9)


@pytest.mark.parametrize("kind", KINDS)
def test_gradient_antisymmetric_and_matches_finite_difference(kind):
    rng = np.random.default_rng(1)
    d = rng.uniform(-H, H, (500, 3))
    g = kernel_gradients(d, H, kind)
    assert np.allclose(kernel_gradients(-d, H, kind), -g, atol=0.0, rtol=0.0)
    eps = 1e-7
    for axis in range(3):
        e = np.zeros(3)
        e[axis] = eps
        r_plus = np.linalg.norm(d + e, axis=1)
        r_minus = np.linalg.norm(d - e, axis=1)
        fd = (kernel_values(r_plus, H, kind) - kernel_values(r_minus, H, kind)) / (2 * eps)
        assert np.allclose(g[:, axis], fd, rtol=1e-4, atol=1e-3 * np.abs(g).max())


@pytest.mark.parametrize("kind", KINDS)
def test_gradient_points_inward(kind):
    """grad_i W(x_i - x_j) points from i towards j: pressure pushes apart, gravity-like pulls never."""
    d = np.array([[0.3 * H, 0.0, 0.0], [0.0, -0.7 * H, 0.0]])
    g = kernel_gradients(d, H, kind)
    assert g[0, 0] < 0 and g[1, 1] > 0


@pytest.mark.parametrize("kind", KINDS)
def test_lattice_sum_close_to_inverse_volume(kind):
    """On the rest lattice sum W ~ 1/s^3 (within 5 % at two spacings): the mass normalisation is mild."""
    s = H / 2
    assert lattice_density_sum(s, H, kind) * s ** 3 == pytest.approx(1.0, rel=0.05)
