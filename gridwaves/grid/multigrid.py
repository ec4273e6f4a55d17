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

Launches, not bytes, bound a V-cycle's small levels, so:

- the levels of at most BOTTOM_CELLS cells (the coarsest included) run as one kernel of
  one thread block, which synchronises between its passes (on the CPU, one thread: a
  red-black sweep's cells do not depend on each other, so the result is the same);
- the first sweep of a level starts from zero (no separate clear), and the residual is
  restricted as it is computed;
- CG keeps all its scalars on the device; alpha, beta and the convergence test
  (||r|| <= tol ||b||) are computed there, and the iterations run in a device-side loop
  (``wp.capture_while``: a conditional node of one CUDA graph for the whole solve), so a
  solve reads the host once, at its end. Without conditional graph nodes (CUDA < 12.4)
  the same loop reads its flag from the host each iteration.

Bytes: the air above the water is no unknown (diagonal 0) but was swept like water.
``set_matrix`` finds the top, the lowest k from which up no fine cell is an unknown
(on coarse levels halved, rounding up, per level), and the fine and middle levels'
kernels skip those cells: in a tank filled to a third, about two thirds of each pass.
What skipped cells hold (anything left by earlier solves) only ever meets a zero
coupling, so it changes nothing; r and Ap are cleared at the start of each solve, so
the dot products, which add only the cells below the top, lose nothing.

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
# the CG's device scalars: r.z, p.Ap, the next r.z, ||r||^2, ||b||^2, iterations, ||r|| / ||b||
S_RZ = wp.constant(0)
S_PAP = wp.constant(1)
S_RZ_NEW = wp.constant(2)
S_RR = wp.constant(3)
S_BB = wp.constant(4)
S_ITERATIONS = wp.constant(5)
S_REL = wp.constant(6)
# Levels of at most this many cells run in the one-block bottom kernel, with this many
# threads on a GPU (the module's default block size, so no second build of the module).
BOTTOM_CELLS = 4096
BOTTOM_THREADS = 256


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


@wp.func
def level_top(top: wp.array(dtype=wp.int32), level: int):
    """The lowest k from which up no cell of the level is an unknown: top[0] on the fine
    grid, halved (rounding up) per level, as coarsening halves z."""
    t = top[0]
    for _l in range(level):
        t = (t + 1) // 2
    return t


@wp.kernel
def find_top(diag: wp.array(dtype=float), nz: int, chunk: int, top: wp.array(dtype=wp.int32)):
    """top[0] = max(top[0], 1 + the highest k of a cell with a non-zero diagonal), one block a chunk."""
    blk, lane = wp.tid()
    stop = wp.min(blk * chunk + chunk, diag.shape[0])
    m = int(0)
    n = blk * chunk + lane
    while n < stop:
        if diag[n] != 0.0:
            m = wp.max(m, n % nz + 1)
        n += wp.block_dim()
    t = wp.tile_max(wp.tile(m))
    if lane == 0:
        wp.atomic_max(top, 0, t[0])


@wp.func
def chunk_cell(g: Grid, n: int):
    """(i, j, k) of the n-th cell in storage order (k fastest)."""
    return wp.vec3i(n // (g.ny * g.nz), (n // g.nz) % g.ny, n % g.nz)


# The CG's vector kernels run a chunk of cells a block (``reduce.chunks``) and add their
# dot product as they go: the same sums, in the same order, as ``reduce.dot`` after them.
@wp.kernel
def apply_stencil_dot(g: Grid, chunk: int, diag: wp.array3d(dtype=float), cx: wp.array3d(dtype=float),
                      cy: wp.array3d(dtype=float), cz: wp.array3d(dtype=float), p: wp.array3d(dtype=float),
                      top: wp.array(dtype=wp.int32), ap: wp.array3d(dtype=float),
                      p_ap: wp.array(dtype=wp.float64)):  # fmt: skip
    """ap = A p below the top; p_ap[0] += p . ap."""
    blk, lane = wp.tid()
    stop = wp.min(blk * chunk + chunk, g.nx * g.ny * g.nz)
    t = top[0]
    acc = wp.float64(0.0)
    n = blk * chunk + lane
    while n < stop:
        c = chunk_cell(g, n)
        if c[2] < t:
            i = c[0]
            j = c[1]
            k = c[2]
            d = diag[i, j, k]
            out = float(0.0)
            if d != 0.0:
                out = d * p[i, j, k] - neighbour_sum(g, cx, cy, cz, p, i, j, k)
            ap[i, j, k] = out
            acc += wp.float64(p[i, j, k]) * wp.float64(out)
        n += wp.block_dim()
    wp.tile_atomic_add(p_ap, wp.tile_sum(wp.tile(acc)))


@wp.kernel
def dot_below_top(g: Grid, chunk: int, a: wp.array3d(dtype=float), b: wp.array3d(dtype=float),
                  top: wp.array(dtype=wp.int32), out: wp.array(dtype=wp.float64)):  # fmt: skip
    """out[0] += a . b over the cells below the top (above it, one of them is zero)."""
    blk, lane = wp.tid()
    stop = wp.min(blk * chunk + chunk, g.nx * g.ny * g.nz)
    t = top[0]
    acc = wp.float64(0.0)
    n = blk * chunk + lane
    while n < stop:
        c = chunk_cell(g, n)
        if c[2] < t:
            acc += wp.float64(a[c[0], c[1], c[2]]) * wp.float64(b[c[0], c[1], c[2]])
        n += wp.block_dim()
    wp.tile_atomic_add(out, wp.tile_sum(wp.tile(acc)))


@wp.kernel
def residual(g: Grid, diag: wp.array3d(dtype=float), cx: wp.array3d(dtype=float), cy: wp.array3d(dtype=float),
             cz: wp.array3d(dtype=float), x: wp.array3d(dtype=float), b: wp.array3d(dtype=float),
             top: wp.array(dtype=wp.int32), r: wp.array3d(dtype=float)):  # fmt: skip
    i, j, k = wp.tid()
    if k >= top[0]:
        return
    d = diag[i, j, k]
    if d == 0.0:
        r[i, j, k] = 0.0
    else:
        r[i, j, k] = b[i, j, k] - d * x[i, j, k] + neighbour_sum(g, cx, cy, cz, x, i, j, k)


@wp.kernel
def gauss_seidel_colour(g: Grid, colour: int, diag: wp.array3d(dtype=float), cx: wp.array3d(dtype=float),
                        cy: wp.array3d(dtype=float), cz: wp.array3d(dtype=float), b: wp.array3d(dtype=float),
                        top: wp.array(dtype=wp.int32), level: int, x: wp.array3d(dtype=float)):  # fmt: skip
    """One colour's sweep, a thread per cell of that colour (launched over (nx, ny, ceil(nz / 2))):
    k = 2 h + (colour + i + j) mod 2 is the h-th cell of the colour in column (i, j)."""
    i, j, h = wp.tid()
    k = 2 * h + (colour + i + j) % 2
    if k >= g.nz or k >= level_top(top, level):
        return
    d = diag[i, j, k]
    if d != 0.0:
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


@wp.func
def residual_at(g: Grid, diag: wp.array3d(dtype=float), cx: wp.array3d(dtype=float), cy: wp.array3d(dtype=float),
                cz: wp.array3d(dtype=float), x: wp.array3d(dtype=float), b: wp.array3d(dtype=float),
                i: int, j: int, k: int):  # fmt: skip
    """(b - A x) at cell (i, j, k); 0 outside the grid and where the cell is not an unknown."""
    if i >= g.nx or j >= g.ny or k >= g.nz:
        return 0.0
    d = diag[i, j, k]
    if d == 0.0:
        return 0.0
    return b[i, j, k] - d * x[i, j, k] + neighbour_sum(g, cx, cy, cz, x, i, j, k)


@wp.kernel
def restrict_residual(fine: Grid, diag: wp.array3d(dtype=float), cx: wp.array3d(dtype=float),
                      cy: wp.array3d(dtype=float), cz: wp.array3d(dtype=float), x: wp.array3d(dtype=float),
                      b: wp.array3d(dtype=float), top: wp.array(dtype=wp.int32), level: int,
                      out: wp.array3d(dtype=float)):  # fmt: skip
    """out = P^T (b - A x): each coarse cell (of level + 1) sums the residuals of its fine cells."""
    I, J, K = wp.tid()
    if K >= level_top(top, level + 1):
        return
    ny = 2
    if fine.dim == 2:
        ny = 1
    s = float(0.0)
    # one loop over the children (in the order a, b, c of coarsen_stencil), with a bound
    # known only at run time: unrolled, the eight stencils take 200 registers a thread
    for n in range(4 * ny):
        s += residual_at(fine, diag, cx, cy, cz, x, b, 2 * I + n // (2 * ny), ny * J + (n // 2) % ny, 2 * K + n % 2)
    out[I, J, K] = s


@wp.kernel
def gauss_seidel_from_zero(g: Grid, diag: wp.array3d(dtype=float), b: wp.array3d(dtype=float),
                           top: wp.array(dtype=wp.int32), level: int, x: wp.array3d(dtype=float)):  # fmt: skip
    """The first (red) sweep from x = 0: x = b / d on red cells, 0 on black ones."""
    i, j, k = wp.tid()
    if k >= level_top(top, level):
        return
    d = diag[i, j, k]
    if (i + j + k) % 2 == 0 and d != 0.0:
        x[i, j, k] = (b[i, j, k] + 0.0) / d
    else:
        x[i, j, k] = 0.0


@wp.kernel
def prolong_add(fine: Grid, coarse: wp.array3d(dtype=float), top: wp.array(dtype=wp.int32), level: int,
                x: wp.array3d(dtype=float)):  # fmt: skip
    i, j, k = wp.tid()
    if k >= level_top(top, level):
        return
    jc = j // 2
    if fine.dim == 2:
        jc = j
    x[i, j, k] = x[i, j, k] + coarse[i // 2, jc, k // 2]


@wp.kernel
def cg_update_x_r(g: Grid, chunk: int, alpha_num: wp.array(dtype=wp.float64), alpha_den: wp.array(dtype=wp.float64),
                  p: wp.array3d(dtype=float), ap: wp.array3d(dtype=float), top: wp.array(dtype=wp.int32),
                  x: wp.array3d(dtype=float), r: wp.array3d(dtype=float), rr: wp.array(dtype=wp.float64)):  # fmt: skip
    """x += alpha p, r -= alpha Ap below the top; rr[0] += r . r."""
    blk, lane = wp.tid()
    stop = wp.min(blk * chunk + chunk, g.nx * g.ny * g.nz)
    t = top[0]
    den = alpha_den[0]
    alpha = float(0.0)
    if den != wp.float64(0.0):
        alpha = float(alpha_num[0] / den)
    acc = wp.float64(0.0)
    n = blk * chunk + lane
    while n < stop:
        c = chunk_cell(g, n)
        if c[2] < t:
            i = c[0]
            j = c[1]
            k = c[2]
            x[i, j, k] = x[i, j, k] + alpha * p[i, j, k]
            rn = r[i, j, k] - alpha * ap[i, j, k]
            r[i, j, k] = rn
            acc += wp.float64(rn) * wp.float64(rn)
        n += wp.block_dim()
    wp.tile_atomic_add(rr, wp.tile_sum(wp.tile(acc)))


@wp.kernel
def cg_update_p(rz_new: wp.array(dtype=wp.float64), rz_old: wp.array(dtype=wp.float64),
                z: wp.array3d(dtype=float), top: wp.array(dtype=wp.int32), p: wp.array3d(dtype=float)):  # fmt: skip
    i, j, k = wp.tid()
    if k >= top[0]:
        return
    old = rz_old[0]
    beta = float(0.0)
    if old != wp.float64(0.0):
        beta = float(rz_new[0] / old)
    p[i, j, k] = z[i, j, k] + beta * p[i, j, k]


# ---- the bottom of the V-cycle in one block -----------------------------------------
# The bottom levels' arrays are views of flat buffers (one per field), level l at
# offset ``levels[l][3]``, so that one kernel can walk all of them.


@wp.func_native("""
#if defined(__CUDA_ARCH__)
__syncthreads();
#endif
""")
def sync_block(): ...


@wp.func
def flat_index(L: wp.vec4i, i: int, j: int, k: int):
    return L[3] + (i * L[1] + j) * L[2] + k


@wp.func
def flat_neighbour_sum(L: wp.vec4i, dim: int, cx: wp.array(dtype=float), cy: wp.array(dtype=float),
                       cz: wp.array(dtype=float), x: wp.array(dtype=float), i: int, j: int, k: int):  # fmt: skip
    """``neighbour_sum`` on a flat level (the same terms in the same order)."""
    c = flat_index(L, i, j, k)
    sx = L[1] * L[2]
    sy = L[2]
    s = float(0.0)
    if i > 0:
        s += cx[c - sx] * x[c - sx]
    if i < L[0] - 1:
        s += cx[c] * x[c + sx]
    if k > 0:
        s += cz[c - 1] * x[c - 1]
    if k < L[2] - 1:
        s += cz[c] * x[c + 1]
    if dim == 3:
        if j > 0:
            s += cy[c - sy] * x[c - sy]
        if j < L[1] - 1:
            s += cy[c] * x[c + sy]
    return s


@wp.func
def flat_cell(L: wp.vec4i, n: int):
    """(i, j, k) of the n-th cell of level L."""
    return wp.vec3i(n // (L[1] * L[2]), (n // L[2]) % L[1], n % L[2])


@wp.func
def flat_smooth(L: wp.vec4i, dim: int, sweeps: int, first: int, from_zero: int, t: int, threads: int,
                diag: wp.array(dtype=float), cx: wp.array(dtype=float), cy: wp.array(dtype=float),
                cz: wp.array(dtype=float), b: wp.array(dtype=float), x: wp.array(dtype=float)):  # fmt: skip
    """``sweeps`` red-black (first = 0) or black-red (1) Gauss-Seidel sweeps over level L,
    this thread's share of each colour, the block waiting after each; from_zero = 1
    starts from x = 0."""
    for s in range(sweeps):
        for h in range(2):
            colour = (first + h) % 2
            for n in range(t, L[0] * L[1] * L[2], threads):
                ijk = flat_cell(L, n)
                c = L[3] + n
                d = diag[c]
                mine = (ijk[0] + ijk[1] + ijk[2]) % 2 == colour and d != 0.0
                if from_zero == 1 and s == 0 and h == 0:
                    if mine:
                        x[c] = (b[c] + 0.0) / d
                    else:
                        x[c] = 0.0
                elif mine:
                    x[c] = (b[c] + flat_neighbour_sum(L, dim, cx, cy, cz, x, ijk[0], ijk[1], ijk[2])) / d
            sync_block()


@wp.func
def flat_residual(L: wp.vec4i, dim: int, diag: wp.array(dtype=float), cx: wp.array(dtype=float),
                  cy: wp.array(dtype=float), cz: wp.array(dtype=float), x: wp.array(dtype=float),
                  b: wp.array(dtype=float), i: int, j: int, k: int):  # fmt: skip
    if i >= L[0] or j >= L[1] or k >= L[2]:
        return 0.0
    c = flat_index(L, i, j, k)
    d = diag[c]
    if d == 0.0:
        return 0.0
    return b[c] - d * x[c] + flat_neighbour_sum(L, dim, cx, cy, cz, x, i, j, k)


@wp.kernel
def bottom_vcycle(dim: int, levels: wp.array(dtype=wp.vec4i), pre_smooth: int, coarsest_sweeps: int, threads: int,
                  diag: wp.array(dtype=float), cx: wp.array(dtype=float), cy: wp.array(dtype=float),
                  cz: wp.array(dtype=float), x: wp.array(dtype=float), b: wp.array(dtype=float)):  # fmt: skip
    """The V-cycle below (and including) the first bottom level, whose b is set: the same
    passes as the level-by-level launches, each followed by a block synchronisation (the
    sweep counts are arguments: unrolled, the kernel would not fit its registers)."""
    t = wp.tid()
    count = levels.shape[0]
    ny = 2
    if dim == 2:
        ny = 1
    for l in range(count - 1):
        L = levels[l]
        flat_smooth(L, dim, pre_smooth, 0, 1, t, threads, diag, cx, cy, cz, b, x)
        C = levels[l + 1]
        for n in range(t, C[0] * C[1] * C[2], threads):
            IJK = flat_cell(C, n)
            s = float(0.0)
            for m in range(4 * ny):
                s += flat_residual(L, dim, diag, cx, cy, cz, x, b, 2 * IJK[0] + m // (2 * ny),
                                   ny * IJK[1] + (m // 2) % ny, 2 * IJK[2] + m % 2)  # fmt: skip
            b[C[3] + n] = s
        sync_block()
    last = levels[count - 1]
    flat_smooth(last, dim, coarsest_sweeps, 0, 1, t, threads, diag, cx, cy, cz, b, x)
    flat_smooth(last, dim, coarsest_sweeps, 1, 0, t, threads, diag, cx, cy, cz, b, x)
    for up in range(count - 1):
        L = levels[count - 2 - up]
        C = levels[count - 1 - up]
        for n in range(t, L[0] * L[1] * L[2], threads):
            ijk = flat_cell(L, n)
            jc = ijk[1] // 2
            if dim == 2:
                jc = ijk[1]
            x[L[3] + n] = x[L[3] + n] + x[flat_index(C, ijk[0] // 2, jc, ijk[2] // 2)]
        sync_block()
        flat_smooth(L, dim, pre_smooth, 1, 0, t, threads, diag, cx, cy, cz, b, x)


@wp.kernel
def cg_check(scalars: wp.array(dtype=wp.float64), tol: wp.float64, max_iterations: int, iterated: int,
             go: wp.array(dtype=wp.int32)):  # fmt: skip
    """After the start (iterated = 0) or an iteration (1): count it, keep r.z for the next
    one, and set go = 1 while ||r|| > tol ||b|| and iterations are left."""
    if iterated == 1:
        scalars[S_RZ] = scalars[S_RZ_NEW]
        scalars[S_ITERATIONS] = scalars[S_ITERATIONS] + wp.float64(1.0)
    bb = scalars[S_BB]
    rel = wp.float64(0.0)
    more = 0
    if bb != wp.float64(0.0):
        rel = wp.sqrt(scalars[S_RR]) / wp.sqrt(bb)
        if rel > tol and scalars[S_ITERATIONS] < wp.float64(max_iterations):
            more = 1
    scalars[S_REL] = rel
    go[0] = more


@wp.kernel
def zero_without_rhs(scalars: wp.array(dtype=wp.float64), x: wp.array3d(dtype=float)):
    """x = 0 when b = 0 (the solution, whatever the guess)."""
    i, j, k = wp.tid()
    if scalars[S_BB] == wp.float64(0.0):
        x[i, j, k] = 0.0


class Level:
    """One level's stencil and its V-cycle vectors x (the correction) and b."""

    def __init__(self, grid: Grid, arrays):
        self.grid = grid
        self.shape = (grid.nx, grid.ny, grid.nz)
        self.diag, self.cx, self.cy, self.cz, self.x, self.b = arrays


def coarse_shape(grid: Grid):
    ny = grid.ny if grid.dim == 2 else (grid.ny + 1) // 2
    return (grid.nx + 1) // 2, ny, (grid.nz + 1) // 2


def hierarchy(grid: Grid, min_size):
    """The grids of the levels, fine to coarse."""
    grids = [grid]
    g = grid
    while True:
        nxc, nyc, nzc = coarse_shape(g)
        axes = (nxc, nzc) if g.dim == 2 else (nxc, nyc, nzc)
        if min(axes) < min_size or (g.nx * g.ny * g.nz) <= COARSEST_CELLS:
            return grids
        g = make_grid((nxc, nyc, nzc), 2.0 * g.dx, g.dim)
        grids.append(g)


def cells(g: Grid):
    return g.nx * g.ny * g.nz


class MultigridPCG:
    """MGPCG on a fixed grid; the stencil changes every step (``set_matrix`` takes it).

    Args:
        grid: the fine grid.
        device: Warp device.
        min_size: stop coarsening once a coarsened axis would fall below this many cells.
    """

    def __init__(self, grid: Grid, device, min_size=2):
        self.device = device
        grids = hierarchy(grid, min_size)
        # levels from the second on that are small enough go to the one-block kernel
        first = next((i for i, g in enumerate(grids) if i > 0 and cells(g) <= BOTTOM_CELLS), len(grids))
        self.first_bottom = first
        zeros = lambda shape: wp.zeros(shape, dtype=float, device=device)  # noqa: E731
        # level 0 uses the caller's stencil and the CG's r and z (set per call)
        self.levels = [Level(grids[0], (None,) * 6)]
        self.levels += [Level(g, [zeros((g.nx, g.ny, g.nz)) for _ in range(6)]) for g in grids[1:first]]
        bottom = grids[first:]
        total = sum(cells(g) for g in bottom)
        self._bottom_flat = [zeros(max(total, 1)) for _ in range(6)]
        rows, offset = [], 0
        for g in bottom:
            views = [a[offset : offset + cells(g)].reshape((g.nx, g.ny, g.nz)) for a in self._bottom_flat]
            self.levels.append(Level(g, views))
            rows.append((g.nx, g.ny, g.nz, offset))
            offset += cells(g)
        self._bottom_levels = wp.array(np.array(rows, dtype=np.int32).reshape(-1, 4), dtype=wp.vec4i, device=device)
        self._bottom_threads = 1 if device.is_cpu else BOTTOM_THREADS
        shape = self.levels[0].shape
        self.n = shape[0] * shape[1] * shape[2]
        self.r, self.z, self.p, self.ap = (zeros(shape) for _ in range(4))
        self.top = wp.zeros(1, dtype=wp.int32, device=device)  # see level_top
        self.scalars = wp.zeros(7, dtype=wp.float64, device=device)
        self.go = wp.zeros(1, dtype=wp.int32, device=device)
        self._graphs = {}
        self.record = True  # False: each solve launched kernel by kernel (the per-kernel profile)

    def set_matrix(self, diag, cx, cy, cz):
        """Take the fine stencil (kept by reference: the solve reads it), find its top and
        build the coarse levels."""
        fine = self.levels[0]
        fine.diag, fine.cx, fine.cy, fine.cz = diag, cx, cy, cz
        self.top.zero_()
        blocks, chunk = reduce.chunks(self.n)
        wp.launch_tiled(find_top, dim=[blocks], inputs=[diag.flatten(), fine.grid.nz, chunk, self.top],
                        block_dim=reduce.BLOCK, device=self.device)  # fmt: skip
        for lo, hi in zip(self.levels[:-1], self.levels[1:]):
            wp.launch(coarsen_stencil, dim=hi.shape,
                      inputs=[lo.grid, lo.diag, lo.cx, lo.cy, lo.cz, GALERKIN_SCALE, hi.diag, hi.cx, hi.cy, hi.cz],
                      device=self.device)  # fmt: skip

    def _sweeps(self, level, b, x, sweeps, order, from_zero=False):
        lvl = self.levels[level]
        for s in range(sweeps):
            for n, colour in enumerate(order):
                if from_zero and s == 0 and n == 0:
                    wp.launch(gauss_seidel_from_zero, dim=lvl.shape, inputs=[lvl.grid, lvl.diag, b, self.top, level, x],
                              device=self.device)  # fmt: skip
                    continue
                wp.launch(gauss_seidel_colour, dim=(lvl.shape[0], lvl.shape[1], (lvl.shape[2] + 1) // 2),
                          inputs=[lvl.grid, colour, lvl.diag, lvl.cx, lvl.cy, lvl.cz, b, self.top, level, x],
                          device=self.device)  # fmt: skip

    def precondition(self, r, z):
        """z = V-cycle(r), approximately A^-1 r."""
        above = self.levels[: self.first_bottom]
        vectors = [(r, z)] + [(lvl.b, lvl.x) for lvl in self.levels[1:]]
        for n, lvl in enumerate(above[:-1] if len(above) == len(self.levels) else above):
            b, x = vectors[n]
            self._sweeps(n, b, x, PRE_SMOOTH, (0, 1), from_zero=True)
            wp.launch(restrict_residual, dim=self.levels[n + 1].shape,
                      inputs=[lvl.grid, lvl.diag, lvl.cx, lvl.cy, lvl.cz, x, b, self.top, n, vectors[n + 1][0]],
                      device=self.device)  # fmt: skip
        if self.first_bottom < len(self.levels):
            threads = self._bottom_threads
            wp.launch(bottom_vcycle, dim=threads,
                      inputs=[self.levels[0].grid.dim, self._bottom_levels, PRE_SMOOTH, COARSEST_SWEEPS, threads,
                              *self._bottom_flat],
                      block_dim=threads, device=self.device)  # fmt: skip
            ascend = above
        else:  # a grid too small for the bottom kernel: its single level is the coarsest
            b, x = vectors[-1]
            self._sweeps(len(self.levels) - 1, b, x, COARSEST_SWEEPS, (0, 1), from_zero=True)
            self._sweeps(len(self.levels) - 1, b, x, COARSEST_SWEEPS, (1, 0))
            ascend = above[:-1]
        for n in reversed(range(len(ascend))):
            lvl = ascend[n]
            b, x = vectors[n]
            wp.launch(prolong_add, dim=lvl.shape, inputs=[lvl.grid, vectors[n + 1][1], self.top, n, x],
                      device=self.device)  # fmt: skip
            self._sweeps(n, b, x, PRE_SMOOTH, (1, 0))

    def _dot(self, a, b, slot):
        reduce.dot(a.flatten(), b.flatten(), self.scalars[slot : slot + 1])

    def _tiled(self, kernel, *inputs):
        """Launch one of the CG's chunked vector kernels (with a dot product) over the fine cells."""
        blocks, chunk = reduce.chunks(self.n)
        wp.launch_tiled(kernel, dim=[blocks], inputs=[self.levels[0].grid, chunk, *inputs], block_dim=reduce.BLOCK,
                        device=self.device)  # fmt: skip

    def _slot(self, slot):
        return self.scalars[slot : slot + 1]

    def _start(self, b, x, tol, max_iterations):
        """r = b - A x, z = M r, p = z; ||b||^2, ||r||^2 and r.z; x = 0 if b = 0; the first test.
        The kernels leave the cells from the top up alone, so r and Ap start at zero there."""
        fine = self.levels[0]
        dev = self.device
        self.scalars.zero_()
        self.r.zero_()
        self.ap.zero_()
        self._dot(b, b, S_BB)
        wp.launch(residual, dim=fine.shape, inputs=[fine.grid, fine.diag, fine.cx, fine.cy, fine.cz, x, b, self.top,
                                                    self.r], device=dev)  # fmt: skip
        self._tiled(dot_below_top, self.r, self.r, self.top, self._slot(S_RR))
        self.precondition(self.r, self.z)
        wp.copy(self.p, self.z)
        self._tiled(dot_below_top, self.r, self.z, self.top, self._slot(S_RZ))
        wp.launch(zero_without_rhs, dim=fine.shape, inputs=[self.scalars, x], device=dev)
        wp.launch(cg_check, dim=1, inputs=[self.scalars, tol, max_iterations, 0, self.go], device=dev)

    def _iterate(self, x, tol, max_iterations):
        """One CG iteration: x and r updated (||r||^2), the next search direction, the test."""
        fine = self.levels[0]
        dev = self.device
        self.scalars[S_PAP : S_RR + 1].zero_()
        self._tiled(apply_stencil_dot, fine.diag, fine.cx, fine.cy, fine.cz, self.p, self.top, self.ap,
                    self._slot(S_PAP))  # fmt: skip
        self._tiled(cg_update_x_r, self._slot(S_RZ), self._slot(S_PAP), self.p, self.ap, self.top, x, self.r,
                    self._slot(S_RR))  # fmt: skip
        self.precondition(self.r, self.z)
        self._tiled(dot_below_top, self.r, self.z, self.top, self._slot(S_RZ_NEW))
        wp.launch(cg_update_p, dim=fine.shape,
                  inputs=[self._slot(S_RZ_NEW), self._slot(S_RZ), self.z, self.top, self.p], device=dev)  # fmt: skip
        wp.launch(cg_check, dim=1, inputs=[self.scalars, tol, max_iterations, 1, self.go], device=dev)

    def _device_loop(self):
        """Whether the iterations can loop on the device's own flag (Warp's CPU graphs can)."""
        return self.device.is_cpu or wp.is_conditional_graph_supported()

    def _record(self, b, x, tol, max_iterations):
        """Record the solve as graphs (CUDA graphs on a GPU, Warp's CPU graphs on the CPU):
        one for the whole solve where the device can loop on its own flag, else the start
        and one iteration. The arrays stay put, so the graphs replay every step."""
        saved = wp.clone(x)
        self._start(b, x, tol, max_iterations)
        self._iterate(x, tol, max_iterations)  # loads every module before the capture
        wp.copy(x, saved)
        tol = wp.float64(tol)

        def capture(body):
            with wp.ScopedCapture(device=self.device, force_module_load=False) as capture:
                body()
            return capture.graph

        if self._device_loop():
            def whole():
                self._start(b, x, tol, max_iterations)
                wp.capture_while(self.go, self._iterate, x=x, tol=tol, max_iterations=max_iterations)

            return (capture(whole),)
        return capture(lambda: self._start(b, x, tol, max_iterations)), capture(
            lambda: self._iterate(x, tol, max_iterations))

    def solve(self, b, x, tol, max_iterations):
        """Solve A x = b to ||r|| <= tol ||b|| (x holds the initial guess and the result).

        Returns:
            (iterations, relative residual).
        """
        fine = self.levels[0]
        if not self.record:
            self._start(b, x, wp.float64(tol), max_iterations)
            while self.go.numpy()[0]:
                self._iterate(x, wp.float64(tol), max_iterations)
            s = self.scalars.numpy()
            return int(s[S_ITERATIONS]), float(s[S_REL])
        key = (b.ptr, x.ptr, fine.diag.ptr, fine.cx.ptr, fine.cy.ptr, fine.cz.ptr, float(tol), int(max_iterations))
        graphs = self._graphs.get(key)
        if graphs is None:
            graphs = self._graphs[key] = self._record(b, x, tol, max_iterations)
        wp.capture_launch(graphs[0])
        if len(graphs) == 2:
            wp.capture_while(self.go, graphs[1])
        s = self.scalars.numpy()  # the one host read of the solve
        return int(s[S_ITERATIONS]), float(s[S_REL])
