"""The SPH smoothing kernel: the cubic B-spline of Monaghan and Lattanzio (1985).

Written as in SPlisHSPlasH, with the *support radius* R (the kernel is zero beyond R)
rather than the smoothing length h = R / 2. With q = r / R,

    W(r)  = sigma * (6 q^3 - 6 q^2 + 1)     0   <= q <= 1/2
          = sigma * 2 (1 - q)^3             1/2 <  q <= 1
          = 0                               q > 1

    sigma = 8 / (pi R^3) in 3D,   40 / (7 pi R^2) in 2D,

so that the integral of W over the plane (2D) or space (3D) is 1, and

    grad W(r) = (6 sigma / R) * q (3 q - 2) * r / |r|     q <= 1/2
              = -(6 sigma / R) * (1 - q)^2 * r / |r|     1/2 < q <= 1.

The support is R = 2 particle spacings in 3D (SPlisHSPlasH's default of four particle
radii: 26 neighbours on a cubic lattice) and R = 2.5 spacings in 2D (20 neighbours on a
square lattice). With R = 2s a 2D particle has 8 neighbours; measured on a still tank,
that leaves the pressure solve too few equations per particle and the lattice too loose:
wall layers and bed rows slide out of line at 15 cm/s within 0.1 s, against 2 to 6 cm/s
with 2.5 spacings at the same step. The dimension enters only through sigma and R, so one
compiled function serves 2D and 3D.
"""

from __future__ import annotations

import math

import numpy as np
import warp as wp

wp.set_module_options({"enable_backward": False})

SUPPORT_SPACINGS = {2: 2.5, 3: 2.0}  # support radius R in particle spacings, by dimension


@wp.struct
class SphKernel:
    """The cubic spline for one support radius and dimension."""

    radius: float  # support radius R (m)
    inv_radius: float  # 1 / R (m^-1): a multiplication where a division would cost more on the GPU
    w_scale: float  # sigma (m^-d)
    grad_scale: float  # 6 sigma / R (m^-(d+1))


def make_kernel(spacing: float, dimensions: int) -> SphKernel:
    """The kernel for particles ``spacing`` apart in ``dimensions`` (2 or 3) dimensions."""
    radius = SUPPORT_SPACINGS[dimensions] * spacing
    if dimensions == 3:
        sigma = 8.0 / (math.pi * radius**3)
    else:
        sigma = 40.0 / (7.0 * math.pi * radius**2)
    kern = SphKernel()
    kern.radius = radius
    kern.inv_radius = 1.0 / radius
    kern.w_scale = sigma
    kern.grad_scale = 6.0 * sigma / radius
    return kern


@wp.func
def kernel_w(r: wp.vec3, kern: SphKernel):
    """W(|r|) (m^-d)."""
    q = wp.length(r) * kern.inv_radius
    if q > 1.0:
        return 0.0
    if q <= 0.5:
        return kern.w_scale * (6.0 * q * q * (q - 1.0) + 1.0)
    t = 1.0 - q
    return kern.w_scale * 2.0 * t * t * t


@wp.func
def kernel_grad(r: wp.vec3, kern: SphKernel):
    """grad W at r = x_i - x_j (m^-(d+1)); zero at r = 0 and beyond the support."""
    d = wp.length(r)
    q = d * kern.inv_radius
    if q > 1.0 or d < 1.0e-9 * kern.radius:
        return wp.vec3(0.0)
    if q <= 0.5:
        s = kern.grad_scale * (3.0 * q - 2.0) * kern.inv_radius  # q / d = 1 / R: no division
    else:
        t = 1.0 - q
        s = -kern.grad_scale * t * t / d
    return s * r


@wp.kernel
def evaluate_kernel(
    offsets: wp.array(dtype=wp.vec3),
    kern: SphKernel,
    w: wp.array(dtype=float),
    grad: wp.array(dtype=wp.vec3),
):
    """W and grad W at each offset r (host-side sums and checks)."""
    i = wp.tid()
    w[i] = kernel_w(offsets[i], kern)
    grad[i] = kernel_grad(offsets[i], kern)


def kernel_values(kern: SphKernel, offsets, device):
    """W and grad W (NumPy, float64 copies) at an (n, 3) array of offsets."""
    r = wp.array(np.asarray(offsets, dtype=np.float32).reshape(-1, 3), dtype=wp.vec3, device=device)
    w = wp.empty(r.shape[0], dtype=float, device=device)
    g = wp.empty(r.shape[0], dtype=wp.vec3, device=device)
    wp.launch(evaluate_kernel, dim=r.shape[0], inputs=[r, kern, w, g], device=device)
    return w.numpy().astype(np.float64), g.numpy().astype(np.float64)


def lattice_offsets(spacing: float, dimensions: int, reach: int):
    """Offsets of the square (2D, in x-z) or cubic lattice points within ``reach`` spacings."""
    n = np.arange(-reach, reach + 1) * spacing
    if dimensions == 2:
        X, Z = np.meshgrid(n, n, indexing="ij")
        return np.stack([X.ravel(), np.zeros(X.size), Z.ravel()], axis=1)
    X, Y, Z = np.meshgrid(n, n, n, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


def lattice_volume(kern: SphKernel, spacing: float, dimensions: int, device) -> float:
    """Particle volume V0 = 1 / sum_j W(x_i - x_j) over a full lattice, so that lattice
    particles have exactly the rest density (m^d). Within 0.1% of spacing^d for this kernel."""
    reach = int(math.ceil(SUPPORT_SPACINGS[dimensions])) + 1
    w, _ = kernel_values(kern, lattice_offsets(spacing, dimensions, reach), device)
    return float(1.0 / w.sum())
