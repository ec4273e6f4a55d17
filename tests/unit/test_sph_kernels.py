"""The SPH smoothing kernel: normalisation, gradient, support, lattice volume."""

import numpy as np
import pytest

from gridwaves.device import init_warp
from gridwaves.sph.kernels import kernel_values, lattice_offsets, lattice_volume, make_kernel

wp = init_warp()
DEVICE = "cpu"
SPACING = 0.01


def _grid(dimensions, radius, n):
    """Midpoint quadrature nodes over [-R, R]^d (x-z plane in 2D) and their cell measure."""
    h = 2.0 * radius / n
    c = -radius + (np.arange(n) + 0.5) * h
    if dimensions == 2:
        X, Z = np.meshgrid(c, c, indexing="ij")
        return np.stack([X.ravel(), np.zeros(X.size), Z.ravel()], axis=1), h * h
    X, Y, Z = np.meshgrid(c, c, c, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1), h**3


@pytest.mark.parametrize("dimensions, n", [(2, 400), (3, 90)])
def test_kernel_integrates_to_one(dimensions, n):
    kern = make_kernel(SPACING, dimensions)
    pts, measure = _grid(dimensions, kern.radius, n)
    w, _ = kernel_values(kern, pts, DEVICE)
    assert w.sum() * measure == pytest.approx(1.0, abs=2e-3)


@pytest.mark.parametrize("dimensions", [2, 3])
def test_gradient_matches_finite_differences(dimensions):
    kern = make_kernel(SPACING, dimensions)
    rng = np.random.default_rng(3)
    r = rng.uniform(-1.0, 1.0, (200, 3)) * kern.radius
    if dimensions == 2:
        r[:, 1] = 0.0
    r = r[(np.linalg.norm(r, axis=1) < 0.98 * kern.radius) & (np.linalg.norm(r, axis=1) > 0.02 * kern.radius)]
    _, grad = kernel_values(kern, r, DEVICE)
    eps = 1e-4 * kern.radius
    fd = np.zeros_like(r)
    for a in range(3):
        if dimensions == 2 and a == 1:
            continue
        e = np.zeros(3)
        e[a] = eps
        wp_, _ = kernel_values(kern, r + e, DEVICE)
        wm, _ = kernel_values(kern, r - e, DEVICE)
        fd[:, a] = (wp_ - wm) / (2 * eps)
    scale = np.abs(grad).max()
    np.testing.assert_allclose(grad, fd, atol=2e-3 * scale)
    # the gradient points towards the neighbour (W falls with distance)
    assert np.all(np.einsum("ij,ij->i", grad, r) < 0)


@pytest.mark.parametrize("dimensions", [2, 3])
def test_compact_support(dimensions):
    kern = make_kernel(SPACING, dimensions)
    d = np.array([0.999, 1.0, 1.001, 1.5, 3.0]) * kern.radius
    r = np.stack([d, np.zeros_like(d), np.zeros_like(d)], axis=1)
    w, g = kernel_values(kern, r, DEVICE)
    assert w[0] > 0.0 and np.all(w[1:] == 0.0) and np.all(g[1:] == 0.0)
    w0, g0 = kernel_values(kern, np.zeros((1, 3)), DEVICE)
    assert w0[0] == pytest.approx(kern.w_scale, rel=1e-6) and np.all(g0 == 0.0)


@pytest.mark.parametrize("dimensions, neighbours", [(2, 20), (3, 26)])
def test_lattice_volume_and_neighbour_count(dimensions, neighbours):
    kern = make_kernel(SPACING, dimensions)
    v0 = lattice_volume(kern, SPACING, dimensions, DEVICE)
    assert v0 == pytest.approx(SPACING**dimensions, rel=1e-3)
    offs = lattice_offsets(SPACING, dimensions, 3)
    w, _ = kernel_values(kern, offs, DEVICE)
    assert np.count_nonzero(w > 0) - 1 == neighbours
