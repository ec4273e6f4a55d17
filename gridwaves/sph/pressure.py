"""The implicit pressure solvers: DFSPH (the default) and IISPH, one Jacobi loop for both.

Both work with kappa_i = rho0 p_i / rho_i^2 (m^2 s^-2), in which the symmetric SPH
pressure acceleration with Akinci boundaries is

    a_i = -sum_j V0 (kappa_i + kappa_j) grad W_ij - sum_b V_b (kappa_i + kappa_b) grad W_ib,   (1)

with kappa_b extrapolated from the fluid (``BoundaryPressure``), and solve for the kappa
that removes the compression a step would cause. The compression predicted with the
pressures kappa is, with the velocities they leave, u = v + dt a(kappa),

    constant density   e_i = c (rho_hat_i - 1) + dt D rho_hat_i/Dt [u]
    divergence-free    e_i = expansion_i + dt D rho_hat_i/Dt [u]             (2)

(D rho_hat/Dt and the expansion as in density.py; c = 1 for a full step, below), that is
e_i = s_i + dt^2 (A kappa)_i with the source s_i of the velocities alone and the matrix A
of Bender and Koschier, whose diagonal is -1/alpha_i (alpha the DFSPH factor). Each
iteration computes u from the current kappa, then updates every particle at once
(Jacobi):

    DFSPH  kappa_i <- kappa_i + alpha_i max(e_i, 0) / dt^2           compression only, omega = 1
    IISPH  kappa_i <- max(kappa_i + omega alpha_i e_i / dt^2, 0)     omega = 0.5

until the mean of max(e_i, 0) is below the tolerance and the minimum number of iterations is
done; then v = v + dt a(kappa). Written with u rather than with a(kappa) and a separate
source, an iteration is the same two neighbour passes, and a solve needs no pass for its
source.

Tolerance per unit time: a step of dt solves to tolerance * min(1, dt / dt_ref), dt_ref the
case's ``time.max_dt``, so that the density error allowed per second does not grow as
steps shorten. With the per-step tolerance a short step passed after two iterations with
the pressure still short (Jacobi hardly reduces the residual of the smooth, hydrostatic
mode), and still water read 0.76 to 1.02 of rho g d depending on the frame interval.
The step control (solver.py) counts the iterations to the untightened tolerance: counting
all of them, a shorter step asked for more iterations, which shortened the step further.

- DFSPH (Bender and Koschier 2017, "Divergence-free SPH for incompressible and viscous
  fluids", IEEE TVCG 23(3); this is the Jacobi form of SPlisHSPlasH's TimeStepDFSPH, which
  is equivalent to the paper's per-iteration velocity updates) runs two such solves per
  step: at constant density on the predicted velocities, and divergence-free after the
  positions and densities were updated, leaving out particles with deficient
  neighbourhoods (fewer than ``min_neighbours``, as in SPlisHSPlasH: at a free surface
  the deficient neighbourhood shows a spurious divergence). Unlike SPlisHSPlasH's, the
  divergence-free solve starts cold, from kappa_div = 0, so its first iteration needs no
  velocity pass (the trial velocities are v): with at least one iteration, as in
  SPlisHSPlasH, a step makes two passes for it where the warm start made three, with the
  same density iterations on the 3D slab at the 1M benchmark's spacing (docs/sph_solver.md,
  "The divergence-free solve starts cold"). Skipping the solve where its source is within
  its tolerance instead lets a deep column's compression build up, which the density
  solve then pays for in iterations.
- IISPH (Ihmsen et al. 2014, "Implicit incompressible SPH", IEEE TVCG 20(3), in the form
  of Koschier et al. 2019, "Smoothed particle hydrodynamics techniques for the physics
  based simulation of fluids and solids", Sec. 3.2) solves at constant density only.

Short steps: c = ``clock[CLOCK_CORRECTION]`` is dt / dt_full for a step the driver
shortened to land on an output time: removing the existing compression within a step of
a few microseconds would take velocities of metres per second. dt_full is the stable
step within ``time.max_dt``: against the stable step alone, every step capped by max_dt
would remove only max_dt / dt_stable of the compression, and a deep column's
compression would build up over the steps.

Warm start: the constant-density solve starts from WARM_START = 0.5 times the previous
step's kappa (Ihmsen et al. 2014; SPlisHSPlasH), times min(1, (dt_previous / dt)^2) so
that the large pressures of a short step (which scale like 1/dt^2) do not carry into a
full one. With compression-only updates this decay is what lets DFSPH pressures fall
again: on the dam break, 0.8 lets the column burst and 1.0 diverges.
SPlisHSPlasH warm-starts only particles whose source is a compression; on a lattice at
rest the source of interior particles is rounding noise around zero, so that rule
warm-starts a random half of them and the checkerboard pressure blows the still tank up
in a few steps: gridwaves warm-starts every particle.

The iteration loops run under ``wp.capture_while``: on a device with conditional graphs
the whole loop is part of the captured step and the host never waits; elsewhere the
condition is read on the host after each iteration.
"""

from __future__ import annotations

from typing import Any

import warp as wp

from .. import reduce
from .boundary import BoundarySamples
from .density import divergence_at
from .gather import list_entry, load_float, load_vec4, load_xyz, padded, store_vector
from ..body_force import CLOCK_DT
from .integration import CLOCK_CORRECTION, CLOCK_WARM
from .kernels import SphKernel, kernel_grad, kernel_w
from .neighbours import NEIGHBOUR_LOOP, NeighbourLists

wp.set_module_options({"enable_backward": False})

WARM_START = 0.5  # share of the previous step's pressure a solve starts from (SPlisHSPlasH)
IISPH_OMEGA = 0.5  # Jacobi relaxation (Ihmsen et al. 2014)
# One, not SPlisHSPlasH's two: a step whose warm start already meets the tolerance takes
# its one update and stops, with the same density error (docs/sph_solver.md, "One
# density iteration at least")
MIN_DENSITY_ITERATIONS = 1
MIN_DIVERGENCE_ITERATIONS = 1
# The divergence solve's tolerance, relative to the density tolerance: SPlisHSPlasH's
# defaults (0.1 % against 0.01 %).
DIVERGENCE_TOLERANCE_RATIO = 10.0

# slots of the per-solve counters; iterations[slot + NOMINAL] is the iteration that first met
# the unscaled tolerance, which the step control counts
DENSITY = 0
DIVERGENCE = 1
NOMINAL = 2


@wp.struct
class BoundaryPressure:
    """Pressures of the boundary samples extrapolated from the fluid (Adami et al. 2012):
    kappa_b = weighted_b / weight_b."""

    weighted: wp.array(dtype=float)  # sum_f W_bf (kappa_f + f . (x_b - x_f))
    weight: wp.array(dtype=float)  # sum_f W_bf


@wp.func
def pressure_acceleration_at(
    i: int,
    lists: NeighbourLists,
    xp: wp.array(dtype=wp.vec4),
    kappa: wp.array(dtype=float),
    fluid_volume: float,
    boundary: BoundarySamples,
    walls: BoundaryPressure,
    kern: SphKernel,
):
    """Eq. (1) at particle i (m s^-2); ``xp`` the padded positions."""
    xi = load_xyz(xp, i)
    ki = kappa[i]
    fluid = wp.vec3(0.0)
    n = lists.fluid_count[i]
    k = int(0)
    while k + 1 < n:  # two neighbours a turn: two gathers in flight, the sums in the same order
        j0 = list_entry(lists.fluid, k, i)
        j1 = list_entry(lists.fluid, k + 1, i)
        fluid += (ki + load_float(kappa, j0)) * kernel_grad(xi - load_xyz(xp, j0), kern)
        fluid += (ki + load_float(kappa, j1)) * kernel_grad(xi - load_xyz(xp, j1), kern)
        k += 2
    if k < n:
        j = list_entry(lists.fluid, k, i)
        fluid += (ki + load_float(kappa, j)) * kernel_grad(xi - load_xyz(xp, j), kern)
    solid = wp.vec3(0.0)
    for k in range(lists.boundary_count[i]):
        b = list_entry(lists.boundary, k, i)
        kb = float(0.0)
        weight = load_float(walls.weight, b)
        if weight > 0.0:  # a sample just inside R can weigh nothing in float32
            kb = wp.max(load_float(walls.weighted, b) / weight, 0.0)  # walls push, never pull
        q = load_vec4(boundary.xv, b)
        solid += (q[3] * (ki + kb)) * kernel_grad(xi - wp.vec3(q[0], q[1], q[2]), kern)
    return -(fluid_volume * fluid + solid)


@wp.func
def scatter_wall_pressure(
    i: int,
    lists: NeighbourLists,
    xp: wp.array(dtype=wp.vec4),
    boundary: BoundarySamples,
    kern: SphKernel,
    ki: float,
    body: wp.vec3,
    walls: BoundaryPressure,
):
    """Add particle i's share W_bf (kappa_f + body . (x_b - x_f)) to weighted_b of its
    boundary samples: the Shepard average of the fluid pressures around b, carried to b
    through the body force as a hydrostatic pressure would be (Adami, Hu and Adams 2012,
    Eq. 27, in kappa = p / rho0). The weights weight_b = sum_f W_bf come from the
    density pass (density.py), whose positions the solve keeps."""
    xi = load_xyz(xp, i)
    for k in range(lists.boundary_count[i]):
        b = list_entry(lists.boundary, k, i)
        xb = load_xyz(boundary.xv, b)
        wp.atomic_add(walls.weighted, b, kernel_w(xi - xb, kern) * (ki + wp.dot(body, xb - xi)))


@wp.kernel(**NEIGHBOUR_LOOP)
def warm_start(
    xp: wp.array(dtype=wp.vec4),
    lists: NeighbourLists,
    boundary: BoundarySamples,
    kern: SphKernel,
    share: float,
    clock: wp.array(dtype=float),
    body: wp.vec3,
    kappa: wp.array(dtype=float),
    walls: BoundaryPressure,
):
    """kappa = share * clock[CLOCK_WARM] * max(kappa, 0), and its wall pressures."""
    i = wp.tid()
    k = share * clock[CLOCK_WARM] * wp.max(kappa[i], 0.0)
    kappa[i] = k
    scatter_wall_pressure(i, lists, xp, boundary, kern, k, body, walls)


@wp.kernel(**NEIGHBOUR_LOOP)
def pressure_velocity(
    xp: wp.array(dtype=wp.vec4),
    lists: NeighbourLists,
    fluid_volume: float,
    boundary: BoundarySamples,
    kern: SphKernel,
    walls: BoundaryPressure,
    clock: wp.array(dtype=float),
    kappa: wp.array(dtype=float),
    v: wp.array(dtype=wp.vec3),
    out: wp.array(dtype=Any),
):
    """out = v + dt a(kappa), Eq. (1): the velocities the pressures kappa leave; padded
    into the solve's trial velocities (vec4, for the update's gathers), or into v itself
    (vec3, in place: a thread reads only its own velocity)."""
    i = wp.tid()
    u = v[i] + clock[CLOCK_DT] * pressure_acceleration_at(i, lists, xp, kappa, fluid_volume, boundary, walls, kern)
    store_vector(out, i, u)


wp.overload(pressure_velocity, {"out": wp.array(dtype=wp.vec4)})
wp.overload(pressure_velocity, {"out": wp.array(dtype=wp.vec3)})


@wp.kernel
def cold_start(v: wp.array(dtype=wp.vec3), kappa: wp.array(dtype=float), trial: wp.array(dtype=wp.vec4)):
    """kappa = 0, so that the first trial velocities are v (padded)."""
    i = wp.tid()
    kappa[i] = 0.0
    trial[i] = padded(v[i])


@wp.kernel(**NEIGHBOUR_LOOP)
def jacobi_update(
    xp: wp.array(dtype=wp.vec4),
    lists: NeighbourLists,
    fluid_volume: float,
    boundary: BoundarySamples,
    kern: SphKernel,
    clock: wp.array(dtype=float),
    trial: wp.array(dtype=wp.vec4),
    constant_density: int,
    density: wp.array(dtype=float),
    expansion: wp.array(dtype=float),
    factor: wp.array(dtype=float),
    min_neighbours: int,
    omega: float,
    compression_only: int,
    body: wp.vec3,
    kappa: wp.array(dtype=float),
    walls: BoundaryPressure,
    error: wp.array(dtype=float),
):
    """One Jacobi update of kappa from the velocities ``trial`` = v + dt a(kappa) (Eq. 2, padded);
    ``error`` = max(e_i, 0) (IISPH: the complementarity residual), the compression
    predicted with kappa before the update. The updated kappa goes on to the walls at
    once (zero ``walls.weighted`` first): the next velocity pass reads it there, and no
    pass of its own is needed."""
    i = wp.tid()
    dt = clock[CLOCK_DT]
    e = dt * divergence_at(i, lists, xp, trial, fluid_volume, boundary, kern)
    if constant_density == 1:
        e += clock[CLOCK_CORRECTION] * (density[i] - 1.0)
    else:
        e += expansion[i]
    if lists.fluid_count[i] + lists.boundary_count[i] < min_neighbours:
        e = 0.0
    k = kappa[i]
    err = wp.max(e, 0.0)
    if compression_only == 1:
        k = k + factor[i] * err / (dt * dt)
    else:
        if k > 0.0:  # complementarity residual: where the pressure pushes, any density error counts
            err = wp.abs(e)
        k = wp.max(k + omega * factor[i] * e / (dt * dt), 0.0)
    kappa[i] = k
    error[i] = err
    scatter_wall_pressure(i, lists, xp, boundary, kern, k, body, walls)


@wp.kernel
def begin_solve(
    slot: int, iterations: wp.array(dtype=int), error_sum: wp.array(dtype=wp.float64), keep_going: wp.array(dtype=int)
):
    iterations[slot] = 0
    iterations[slot + NOMINAL] = 0
    error_sum[0] = wp.float64(0.0)
    keep_going[0] = 1


@wp.kernel
def check_convergence(
    error_sum: wp.array(dtype=wp.float64),
    count: int,
    tolerance: float,
    reference_dt: float,
    clock: wp.array(dtype=float),
    min_iterations: int,
    max_iterations: int,
    slot: int,
    iterations: wp.array(dtype=int),
    keep_going: wp.array(dtype=int),
):
    """Count the iteration; go on while below the minimum, or the mean error is above the
    tolerance scaled to the step, and the limit is not reached. iterations[slot + NOMINAL]
    gets the iteration that first met the unscaled tolerance (the last one, if none did).
    The error sum is cleared for the next iteration."""
    it = iterations[slot] + 1
    iterations[slot] = it
    mean = float(error_sum[0] / wp.float64(count))
    error_sum[0] = wp.float64(0.0)
    if iterations[slot + NOMINAL] == 0 and it >= min_iterations and mean <= tolerance:
        iterations[slot + NOMINAL] = it
    go = int(0)
    if (it < min_iterations or mean > tolerance * wp.min(1.0, clock[CLOCK_DT] / reference_dt)) and it < max_iterations:
        go = 1
    elif iterations[slot + NOMINAL] == 0:
        iterations[slot + NOMINAL] = it
    keep_going[0] = go


class PressureSolver:
    """The Jacobi pressure solves of one method.

    Args:
        method: "dfsph" or "iisph".
        fluid: ``particles.Fluid``.
        lists: ``neighbours.NeighbourLists``.
        boundary: ``boundary.BoundarySamples``.
        kern: ``kernels.SphKernel``.
        fluid_volume: V0 (m^d).
        clock: the device clock (integration.py).
        settings: the case's ``SphSettings`` (tolerance, iteration limit).
        reference_dt: the step (s) at which the tolerance applies unscaled (``time.max_dt``).
        min_neighbours: fewest neighbours for the divergence solve to act on a particle.
        gravity: (0, 0, -g), the body force that carries pressure into the walls (m s^-2).
        device: Warp device.
    """

    def __init__(self, method, fluid, lists, boundary, kern, fluid_volume, clock, settings, reference_dt,
                 min_neighbours, gravity, device):  # fmt: skip
        self.method = method
        self.fluid = fluid
        self.lists = lists
        self.boundary = boundary
        self.kern = kern
        self.fluid_volume = float(fluid_volume)
        self.clock = clock
        self.device = device
        self.min_neighbours = int(min_neighbours)
        self.gravity = gravity
        nb = boundary.x.shape[0]
        self.walls = BoundaryPressure()
        self.walls.weighted = wp.zeros(nb, dtype=float, device=device)
        self.walls.weight = wp.zeros(nb, dtype=float, device=device)
        self.tolerance = float(settings.density_tolerance)
        self.divergence_tolerance = DIVERGENCE_TOLERANCE_RATIO * self.tolerance
        self.reference_dt = float(reference_dt)
        self.max_iterations = int(settings.max_iterations)
        # DFSPH: compression-only updates, omega = 1 (SPlisHSPlasH); IISPH: signed, relaxed
        self.omega, self.compression_only = (1.0, 1) if method == "dfsph" else (IISPH_OMEGA, 0)
        n = fluid.count
        self.trial = wp.zeros(n, dtype=wp.vec4, device=device)  # v + dt a(kappa) within a solve, padded
        self.error = wp.zeros(n, dtype=float, device=device)
        self.iterations = wp.zeros(2 * NOMINAL, dtype=int, device=device)  # both solves, then their nominal counts
        self._error_sum = wp.zeros(1, dtype=wp.float64, device=device)
        self._keep_going = wp.zeros(1, dtype=int, device=device)

    def correct_density(self):
        """Constant-density solve on the predicted velocities v* (updates v and kappa)."""
        self._solve(self.fluid.kappa, 1, 0, self.gravity, DENSITY, self.tolerance, MIN_DENSITY_ITERATIONS,
                    self.compression_only)  # fmt: skip

    def correct_divergence(self):
        """Divergence-free solve on the velocities at the new positions (DFSPH; updates v and
        kappa_div), with the expansion the density pass computed, from kappa_div = 0.
        IISPH has no such stage and leaves the state alone."""
        if self.method == "dfsph":
            self._solve(self.fluid.kappa_div, 0, self.min_neighbours, wp.vec3(0.0), DIVERGENCE,
                        self.divergence_tolerance, MIN_DIVERGENCE_ITERATIONS, 1, cold=True)  # fmt: skip

    def _geometry(self):
        """The leading arguments of every neighbour-sum kernel."""
        return [self.fluid.xp, self.lists, self.fluid_volume, self.boundary, self.kern]

    def _solve(self, kappa, constant_density, min_neighbours, body, slot, tolerance, min_iterations, compression_only,
               cold=False):  # fmt: skip
        """One Jacobi solve for ``kappa``; ``body`` carries the pressure into the walls,
        whose weights the density pass left in ``walls.weight``. A warm solve starts from
        WARM_START times the previous kappa, a cold one from kappa = 0."""
        f = self.fluid
        dev = self.device
        walls = self.walls
        walls.weighted.zero_()
        if cold:
            wp.launch(cold_start, dim=f.count, inputs=[f.v, kappa, self.trial], device=dev)
        else:
            wp.launch(warm_start, dim=f.count,
                      inputs=[f.xp, self.lists, self.boundary, self.kern, WARM_START, self.clock, body, kappa, walls],
                      device=dev)  # fmt: skip
        wp.launch(begin_solve, dim=1, inputs=[slot, self.iterations, self._error_sum, self._keep_going], device=dev)

        def update():
            wp.launch(jacobi_update, dim=f.count,
                      inputs=[*self._geometry(), self.clock, self.trial, int(constant_density), f.density, f.expansion,
                              f.factor, int(min_neighbours), self.omega, compression_only, body, kappa, walls,
                              self.error], device=dev)  # fmt: skip
            # gridwaves.reduce allocates nothing (wp.utils.array_sum does, which a CUDA
            # conditional graph body may not) and sums in float64; check_convergence clears
            # the sum for the next iteration
            reduce.total(self.error, self._error_sum)
            wp.launch(check_convergence, dim=1,
                      inputs=[self._error_sum, f.count, float(tolerance), self.reference_dt, self.clock, min_iterations,
                              self.max_iterations, slot, self.iterations, self._keep_going],
                      device=dev)  # fmt: skip

        def iteration():
            wp.launch(pressure_velocity, dim=f.count,
                      inputs=[*self._geometry(), walls, self.clock, kappa, f.v, self.trial], device=dev)  # fmt: skip
            walls.weighted.zero_()  # read above; the update below scatters the new pressures
            update()

        if cold:  # kappa = 0: the first iteration's trial velocities are v, set by cold_start
            update()
        wp.capture_while(self._keep_going, iteration)
        wp.launch(pressure_velocity, dim=f.count, inputs=[*self._geometry(), walls, self.clock, kappa, f.v, f.v],
                  device=dev)  # fmt: skip
