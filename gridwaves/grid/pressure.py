"""The pressure projection: the Poisson system, its right-hand side and the gradient update.

Unknowns are q = p dt / rho in the water cells. With face open fractions w_f (solids)
and the ghost-fluid treatment of the free surface (Gibou et al. 2002; Enright et al.
2003), the discrete system scaled by dx^2 is

    sum_f w_f (q_i - q_f) = -dx sum_f s_f w_f u*_f          for each water cell i

where q_f is the neighbour's unknown for a water neighbour and, for an air neighbour,
the ghost value q_i (1 - 1/theta) that puts p = 0 on the surface at the fraction
theta = phi_i / (phi_i - phi_nb) of the way (so the term becomes w_f q_i / theta), and
s_f = +1 on the cell's high faces, -1 on its low faces. The matrix is stored as a
stencil: ``diag`` per cell and the couplings cx, cy, cz between a cell and its +x, +y,
+z neighbour (A_ij = -c). The velocity update is u_f -= (q_R - q_L) / dx with the same
ghost values, which leaves a divergence-free field to the solver's tolerance.
"""

from __future__ import annotations

import warp as wp

from .layout import Grid

wp.set_module_options({"enable_backward": False})

THETA_MIN = 0.05  # smallest surface fraction: bounds 1/theta and the system's conditioning


@wp.func
def face_weight_between(g: Grid, wu: wp.array3d(dtype=float), wv: wp.array3d(dtype=float),
                        ww: wp.array3d(dtype=float), i: int, j: int, k: int, axis: int, high: int):  # fmt: skip
    """Open fraction of the face of cell (i, j, k) on its low (high = 0) or high side along axis."""
    if axis == 0:
        return wu[i + high, j, k]
    if axis == 1:
        return wv[i, j + high, k]
    return ww[i, j, k + high]


@wp.kernel
def mark_active(g: Grid, phi: wp.array3d(dtype=float), wu: wp.array3d(dtype=float), wv: wp.array3d(dtype=float),
                ww: wp.array3d(dtype=float), active: wp.array3d(dtype=wp.int8)):  # fmt: skip
    """A cell is an unknown if it holds water and has at least one open face."""
    i, j, k = wp.tid()
    open_area = wu[i, j, k] + wu[i + 1, j, k] + ww[i, j, k] + ww[i, j, k + 1]
    if g.dim == 3:
        open_area += wv[i, j, k] + wv[i, j + 1, k]
    if phi[i, j, k] < 0.0 and open_area > 0.0:
        active[i, j, k] = wp.int8(1)
    else:
        active[i, j, k] = wp.int8(0)


@wp.func
def theta(phi_in: float, phi_out: float):
    return wp.max(phi_in / (phi_in - phi_out), THETA_MIN)


@wp.kernel
def build_system(
    g: Grid,
    phi: wp.array3d(dtype=float),
    active: wp.array3d(dtype=wp.int8),
    wu: wp.array3d(dtype=float),
    wv: wp.array3d(dtype=float),
    ww: wp.array3d(dtype=float),
    diag: wp.array3d(dtype=float),
    cx: wp.array3d(dtype=float),
    cy: wp.array3d(dtype=float),
    cz: wp.array3d(dtype=float),
):
    i, j, k = wp.tid()
    cx[i, j, k] = 0.0
    cy[i, j, k] = 0.0
    cz[i, j, k] = 0.0
    diag[i, j, k] = 0.0
    if active[i, j, k] == wp.int8(0):
        return
    n = wp.vec3i(g.nx, g.ny, g.nz)
    d = float(0.0)
    naxes = 3
    for axis in range(naxes):
        if axis == 1 and g.dim == 2:
            continue
        for high in range(2):
            nb = wp.vec3i(i, j, k)
            nb[axis] = nb[axis] + 2 * high - 1
            wf = face_weight_between(g, wu, wv, ww, i, j, k, axis, high)
            if wf <= 0.0 or nb[axis] < 0 or nb[axis] >= n[axis]:
                continue
            if active[nb[0], nb[1], nb[2]] == wp.int8(1):
                d += wf
                if high == 1:
                    if axis == 0:
                        cx[i, j, k] = wf
                    elif axis == 1:
                        cy[i, j, k] = wf
                    else:
                        cz[i, j, k] = wf
            elif phi[nb[0], nb[1], nb[2]] >= 0.0:
                d += wf / theta(phi[i, j, k], phi[nb[0], nb[1], nb[2]])
    diag[i, j, k] = d


@wp.kernel
def divergence_rhs(g: Grid, active: wp.array3d(dtype=wp.int8), wu: wp.array3d(dtype=float),
                   wv: wp.array3d(dtype=float), ww: wp.array3d(dtype=float), u: wp.array3d(dtype=float),
                   v: wp.array3d(dtype=float), w: wp.array3d(dtype=float), b: wp.array3d(dtype=float)):  # fmt: skip
    """b = -dx * (weighted divergence of u*) in water cells, 0 elsewhere."""
    i, j, k = wp.tid()
    if active[i, j, k] == wp.int8(0):
        b[i, j, k] = 0.0
        return
    div = wu[i + 1, j, k] * u[i + 1, j, k] - wu[i, j, k] * u[i, j, k]
    div += ww[i, j, k + 1] * w[i, j, k + 1] - ww[i, j, k] * w[i, j, k]
    if g.dim == 3:
        div += wv[i, j + 1, k] * v[i, j + 1, k] - wv[i, j, k] * v[i, j, k]
    b[i, j, k] = -g.dx * div


@wp.kernel
def subtract_gradient(
    g: Grid,
    c: int,
    phi: wp.array3d(dtype=float),
    active: wp.array3d(dtype=wp.int8),
    weight: wp.array3d(dtype=float),
    q: wp.array3d(dtype=float),
    vel: wp.array3d(dtype=float),
    valid: wp.array3d(dtype=wp.int8),
):
    """u_f -= (q_R - q_L) / dx on faces next to water; marks the faces it set as valid."""
    i, j, k = wp.tid()
    valid[i, j, k] = wp.int8(0)
    if weight[i, j, k] <= 0.0:
        return
    hi = wp.vec3i(i, j, k)
    lo = wp.vec3i(i, j, k)
    lo[c] = lo[c] - 1
    n = wp.vec3i(g.nx, g.ny, g.nz)
    if lo[c] < 0 or hi[c] >= n[c]:
        return
    a_lo = active[lo[0], lo[1], lo[2]] == wp.int8(1)
    a_hi = active[hi[0], hi[1], hi[2]] == wp.int8(1)
    if not a_lo and not a_hi:
        return
    q_lo = float(0.0)
    q_hi = float(0.0)
    if a_lo:
        q_lo = q[lo[0], lo[1], lo[2]]
    if a_hi:
        q_hi = q[hi[0], hi[1], hi[2]]
    p_lo = phi[lo[0], lo[1], lo[2]]
    p_hi = phi[hi[0], hi[1], hi[2]]
    if a_lo and not a_hi:
        if p_hi < 0.0:
            return  # water behind a closed cell: not a free surface
        q_hi = q_lo * (1.0 - 1.0 / theta(p_lo, p_hi))
    if a_hi and not a_lo:
        if p_lo < 0.0:
            return
        q_lo = q_hi * (1.0 - 1.0 / theta(p_hi, p_lo))
    vel[i, j, k] = vel[i, j, k] - (q_hi - q_lo) * g.inv_dx
    valid[i, j, k] = wp.int8(1)


@wp.kernel
def accumulate_pressure(active: wp.array3d(dtype=wp.int8), q: wp.array3d(dtype=float), rho: float,
                        pressure_sum: wp.array3d(dtype=float)):  # fmt: skip
    """pressure_sum += p dt = rho q in water cells, once per step: the frame's pressure
    integral. The output is its mean over the frame, because p = rho q / dt of one step
    depends on that step's length (docs/grid_solver.md)."""
    i, j, k = wp.tid()
    if active[i, j, k] != wp.int8(0):
        pressure_sum[i, j, k] = pressure_sum[i, j, k] + rho * q[i, j, k]
