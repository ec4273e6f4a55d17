"""Multigrid-preconditioned conjugate gradients (MGPCG) for the pressure system, in Warp.

The preconditioner is one V-cycle on a hierarchy built from the fine stencil by
aggregating 2 x 2 x 2 cells (2 x 2 in 2D): with piecewise-constant prolongation P the
Galerkin product P^T A P is again a 7-point (5-point) stencil, so every level keeps the
free-surface (Dirichlet) terms and the fractional solid weights of the level below. It
is scaled by 1/2, which is what makes the aggregated operator match a re-discretised
Laplacian on the coarse spacing (in 1D, 2D and 3D alike); without it the coarse
corrections come out half as large as they should. Smoothing is red-black Gauss-Seidel,
forward (red, black) on the way down and backward (black, red) on the way up, so the
V-cycle is a symmetric positive-definite preconditioner as CG needs. The coarsest
level gets many symmetric sweeps.

The CG keeps its vectors on the device and reads back one float per iteration for the
convergence test (||r|| <= tol ||b||); alpha and beta are computed on the device.
Reference: McAdams, Sifakis and Teran 2010, "A parallel multigrid Poisson solver for
fluids simulation on large grids" (the structure; the coarse operator here differs).
"""

from __future__ import annotations

import numpy as np
import warp as wp

from .. import reduce
from .layout import Grid, make_grid

wp.set_module_options({"enable_backward": False})

PRE_SMOOTH = 2
# The coarsest grid (at most COARSEST_CELLS cells) gets this many red-black sweeps, then
# as many black-red ones, which keeps the V-cycle symmetric. (An exact solve in one
# thread would walk the cells serially, which on a GPU costs more than these launches.)
COARSEST_SWEEPS = 10
COARSEST_CELLS = 512
GALERKIN_SCALE = 0.5


@wp.func
def neighbour_sum(g: Grid, cx: wp.array3d(dtype=float), cy: wp.array3d(dtype=float), cz: wp.array3d(dtype=float),
                  x: wp.array3d(dtype=float), i: int, j: int, k: int):  # fmt: skip
    """sum over neighbours of c_ij x_j, i.e. minus the off-diagonal part of (A x)_i."""
    s = float(0.0)
    if i > 0:
        s += cx[i - 1, j, k] * x[i - 1, j, k]
    if i < g.nx - 1:
        s += cx[i, j, k] * x[i + 1, j, k]
    if k > 0:
        s += cz[i, j, k - 1] * x[i, j, k - 1]
    if k < g.nz - 1:
        s += cz[i, j, k] * x[i, j, k + 1]
    if g.dim == 3:
        if j > 0:
            s += cy[i, j - 1, k] * x[i, j - 1, k]
        if j < g.ny - 1:
            s += cy[i, j, k] * x[i, j + 1, k]
    return s


@wp.kernel
def apply_stencil(g: Grid, diag: wp.array3d(dtype=float), cx: wp.array3d(dtype=float), cy: wp.array3d(dtype=float),
                  cz: wp.array3d(dtype=float), x: wp.array3d(dtype=float), out: wp.array3d(dtype=float)):  # fmt: skip
    i, j, k = wp.tid()
    d = diag[i, j, k]
    if d == 0.0:
        out[i, j, k] = 0.0
    else:
        out[i, j, k] = d * x[i, j, k] - neighbour_sum(g, cx, cy, cz, x, i, j, k)


@wp.kernel
def residual(g: Grid, diag: wp.array3d(dtype=float), cx: wp.array3d(dtype=float), cy: wp.array3d(dtype=float),
             cz: wp.array3d(dtype=float), x: wp.array3d(dtype=float), b: wp.array3d(dtype=float),
             r: wp.array3d(dtype=float)):  # fmt: skip
    i, j, k = wp.tid()
    d = diag[i, j, k]
    if d == 0.0:
        r[i, j, k] = 0.0
    else:
        r[i, j, k] = b[i, j, k] - d * x[i, j, k] + neighbour_sum(g, cx, cy, cz, x, i, j, k)


@wp.kernel
def gauss_seidel_colour(g: Grid, colour: int, diag: wp.array3d(dtype=float), cx: wp.array3d(dtype=float),
                        cy: wp.array3d(dtype=float), cz: wp.array3d(dtype=float), b: wp.array3d(dtype=float),
                        x: wp.array3d(dtype=float)):  # fmt: skip
    i, j, k = wp.tid()
    d = diag[i, j, k]
    if (i + j + k) % 2 == colour and d != 0.0:
        x[i, j, k] = (b[i, j, k] + neighbour_sum(g, cx, cy, cz, x, i, j, k)) / d


@wp.func
def child_value(a: wp.array3d(dtype=float), i: int, j: int, k: int):
    if i < a.shape[0] and j < a.shape[1] and k < a.shape[2]:
        return a[i, j, k]
    return 0.0


@wp.kernel
def coarsen_stencil(
    fine: Grid,
    fdiag: wp.array3d(dtype=float),
    fcx: wp.array3d(dtype=float),
    fcy: wp.array3d(dtype=float),
    fcz: wp.array3d(dtype=float),
    scale: float,
    cdiag: wp.array3d(dtype=float),
    ccx: wp.array3d(dtype=float),
    ccy: wp.array3d(dtype=float),
    ccz: wp.array3d(dtype=float),
):
    """scale * P^T A P for piecewise-constant P over 2x2x2 (2x1x2 in 2D) aggregates."""
    I, J, K = wp.tid()
    ny = 2
    if fine.dim == 2:
        ny = 1
    d = float(0.0)
    sx = float(0.0)
    sy = float(0.0)
    sz = float(0.0)
    for a in range(2):
        for b in range(ny):
            for c in range(2):
                i = 2 * I + a
                j = ny * J + b
                k = 2 * K + c
                d += child_value(fdiag, i, j, k)
                # couplings inside the aggregate count twice (A_ij and A_ji), with minus sign
                if a == 0:
                    d -= 2.0 * child_value(fcx, i, j, k) * wp.where(i + 1 < fine.nx, 1.0, 0.0)
                if c == 0:
                    d -= 2.0 * child_value(fcz, i, j, k) * wp.where(k + 1 < fine.nz, 1.0, 0.0)
                if fine.dim == 3 and b == 0:
                    d -= 2.0 * child_value(fcy, i, j, k) * wp.where(j + 1 < fine.ny, 1.0, 0.0)
                # couplings leaving the aggregate towards +x, +y, +z
                if a == 1:
                    sx += child_value(fcx, i, j, k)
                if c == 1:
                    sz += child_value(fcz, i, j, k)
                if fine.dim == 3 and b == 1:
                    sy += child_value(fcy, i, j, k)
    cdiag[I, J, K] = scale * d
    ccx[I, J, K] = scale * sx
    ccy[I, J, K] = scale * sy
    ccz[I, J, K] = scale * sz


@wp.kernel
def restrict_sum(fine: Grid, r: wp.array3d(dtype=float), out: wp.array3d(dtype=float)):
    I, J, K = wp.tid()
    ny = 2
    if fine.dim == 2:
        ny = 1
    s = float(0.0)
    for a in range(2):
        for b in range(ny):
            for c in range(2):
                s += child_value(r, 2 * I + a, ny * J + b, 2 * K + c)
    out[I, J, K] = s


@wp.kernel
def prolong_add(fine: Grid, coarse: wp.array3d(dtype=float), x: wp.array3d(dtype=float)):
    i, j, k = wp.tid()
    jc = j // 2
    if fine.dim == 2:
        jc = j
    x[i, j, k] = x[i, j, k] + coarse[i // 2, jc, k // 2]


@wp.kernel
def cg_update_x_r(alpha_num: wp.array(dtype=wp.float64), alpha_den: wp.array(dtype=wp.float64),
                  p: wp.array(dtype=float), ap: wp.array(dtype=float), x: wp.array(dtype=float),
                  r: wp.array(dtype=float)):  # fmt: skip
    i = wp.tid()
    den = alpha_den[0]
    alpha = float(0.0)
    if den != wp.float64(0.0):
        alpha = float(alpha_num[0] / den)
    x[i] = x[i] + alpha * p[i]
    r[i] = r[i] - alpha * ap[i]


@wp.kernel
def cg_update_p(rz_new: wp.array(dtype=wp.float64), rz_old: wp.array(dtype=wp.float64), z: wp.array(dtype=float),
                p: wp.array(dtype=float)):  # fmt: skip
    i = wp.tid()
    old = rz_old[0]
    beta = float(0.0)
    if old != wp.float64(0.0):
        beta = float(rz_new[0] / old)
    p[i] = z[i] + beta * p[i]


class Level:
    def __init__(self, grid: Grid, device):
        shape = (grid.nx, grid.ny, grid.nz)
        self.grid = grid
        self.shape = shape
        self.diag, self.cx, self.cy, self.cz, self.x, self.b, self.r = (
            wp.zeros(shape, dtype=float, device=device) for _ in range(7)
        )


def coarse_shape(grid: Grid):
    ny = grid.ny if grid.dim == 2 else (grid.ny + 1) // 2
    return (grid.nx + 1) // 2, ny, (grid.nz + 1) // 2


class MultigridPCG:
    """MGPCG on a fixed grid; the stencil changes every step (``solve`` takes it).

    Args:
        grid: the fine grid.
        device: Warp device.
        min_size: stop coarsening once a coarsened axis would fall below this many cells.
    """

    def __init__(self, grid: Grid, device, min_size=2):
        self.device = device
        self.levels = [Level(grid, device)]
        g = grid
        while True:
            nxc, nyc, nzc = coarse_shape(g)
            axes = (nxc, nzc) if g.dim == 2 else (nxc, nyc, nzc)
            if min(axes) < min_size or (g.nx * g.ny * g.nz) <= COARSEST_CELLS:
                break
            g = make_grid((nxc, nyc, nzc), 2.0 * g.dx, g.dim)
            self.levels.append(Level(g, device))
        shape = self.levels[0].shape
        n = shape[0] * shape[1] * shape[2]
        self.n = n
        self.r, self.z, self.p, self.ap = (wp.zeros(shape, dtype=float, device=device) for _ in range(4))
        self.scalars = wp.zeros(4, dtype=wp.float64, device=device)  # rz, pAp, rz_new, rr
        self._rz = self.scalars[0:1]
        self._graphs = {}

    def set_matrix(self, diag, cx, cy, cz):
        """Take the fine stencil (copied into level 0) and build the coarse levels."""
        fine = self.levels[0]
        for src, dst in ((diag, fine.diag), (cx, fine.cx), (cy, fine.cy), (cz, fine.cz)):
            wp.copy(dst, src)
        for lo, hi in zip(self.levels[:-1], self.levels[1:]):
            wp.launch(coarsen_stencil, dim=hi.shape,
                      inputs=[lo.grid, lo.diag, lo.cx, lo.cy, lo.cz, GALERKIN_SCALE, hi.diag, hi.cx, hi.cy, hi.cz],
                      device=self.device)  # fmt: skip

    def _smooth(self, lvl: Level, sweeps, order):
        for _ in range(sweeps):
            for colour in order:
                wp.launch(gauss_seidel_colour, dim=lvl.shape,
                          inputs=[lvl.grid, colour, lvl.diag, lvl.cx, lvl.cy, lvl.cz, lvl.b, lvl.x],
                          device=self.device)  # fmt: skip

    def precondition(self, r, z):
        """z = V-cycle(r), approximately A^-1 r."""
        top = self.levels[0]
        wp.copy(top.b, r)
        for lvl, nxt in zip(self.levels[:-1], self.levels[1:]):
            lvl.x.zero_()
            self._smooth(lvl, PRE_SMOOTH, (0, 1))
            wp.launch(residual, dim=lvl.shape, inputs=[lvl.grid, lvl.diag, lvl.cx, lvl.cy, lvl.cz, lvl.x, lvl.b, lvl.r],
                      device=self.device)  # fmt: skip
            wp.launch(restrict_sum, dim=nxt.shape, inputs=[lvl.grid, lvl.r, nxt.b], device=self.device)
        last = self.levels[-1]
        last.x.zero_()
        self._smooth(last, COARSEST_SWEEPS, (0, 1))
        self._smooth(last, COARSEST_SWEEPS, (1, 0))
        for lvl, nxt in zip(reversed(self.levels[:-1]), reversed(self.levels[1:])):
            wp.launch(prolong_add, dim=lvl.shape, inputs=[lvl.grid, nxt.x, lvl.x], device=self.device)
            self._smooth(lvl, PRE_SMOOTH, (1, 0))
        wp.copy(z, top.x)

    def _dot(self, a, b, slot):
        out = self.scalars[slot : slot + 1]
        out.zero_()
        reduce.dot(a.flatten(), b.flatten(), out)
        return out

    def _start(self, b, x):
        """||b||^2 to slot 3 ... then r = b - A x (||r||^2 to slot 1), z = M r, p = z, rz = r.z."""
        top = self.levels[0]
        self._dot(b, b, 3)
        wp.launch(residual, dim=top.shape, inputs=[top.grid, top.diag, top.cx, top.cy, top.cz, x, b, self.r],
                  device=self.device)  # fmt: skip
        self._dot(self.r, self.r, 1)
        self.precondition(self.r, self.z)
        wp.copy(self.p, self.z)
        self._dot(self.r, self.z, 0)

    def _iterate(self):
        """One CG iteration: x and r updated (||r||^2 to slot 3), then the next search direction."""
        top = self.levels[0]
        dev = self.device
        xf, rf, zf, pf, apf = self._flat
        wp.launch(apply_stencil, dim=top.shape, inputs=[top.grid, top.diag, top.cx, top.cy, top.cz, self.p, self.ap],
                  device=dev)  # fmt: skip
        pap = self._dot(self.p, self.ap, 1)
        wp.launch(cg_update_x_r, dim=self.n, inputs=[self._rz, pap, pf, apf, xf, rf], device=dev)
        self._dot(self.r, self.r, 3)
        self.precondition(self.r, self.z)
        rz_new = self._dot(self.r, self.z, 2)
        wp.launch(cg_update_p, dim=self.n, inputs=[rz_new, self._rz, zf, pf], device=dev)
        wp.copy(self._rz, rz_new)

    def _capture(self, b, x):
        """Record the start and one iteration as graphs (CUDA graphs on a GPU, Warp's CPU
        graphs on the CPU): launch overhead, not bandwidth, bounds a V-cycle's many small
        coarse-level kernels. The arrays stay put, so the graphs replay every step."""
        saved = wp.clone(x)
        self._flat = (x.flatten(), self.r.flatten(), self.z.flatten(), self.p.flatten(), self.ap.flatten())
        self._start(b, x)
        self._iterate()  # loads every module before the capture
        graphs = []
        for body in (lambda: self._start(b, x), self._iterate):
            with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
                body()
            graphs.append(capture.graph)
        self._graphs[(b.ptr, x.ptr)] = graphs
        wp.copy(x, saved)

    def solve(self, b, x, tol, max_iterations):
        """Solve A x = b to ||r|| <= tol ||b|| (x holds the initial guess and the result).

        Returns:
            (iterations, relative residual).
        """
        key = (b.ptr, x.ptr)
        if key not in self._graphs:
            self._capture(b, x)
        start, iterate = self._graphs[key]
        wp.capture_launch(start)
        s = self.scalars.numpy()  # one read: ||b||^2 and ||r||^2
        bnorm, rel = float(np.sqrt(s[3])), float(np.sqrt(s[1]))
        if bnorm == 0.0:
            x.zero_()
            return 0, 0.0
        rel /= bnorm
        if rel <= tol:
            return 0, rel
        for it in range(1, max_iterations + 1):
            wp.capture_launch(iterate)
            rel = float(np.sqrt(self.scalars[3:4].numpy()[0])) / bnorm
            if rel <= tol:
                return it, rel
        return max_iterations, rel
