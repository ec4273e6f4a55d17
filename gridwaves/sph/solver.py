"""The SPH solver: one object per run, implementing gridwaves.simulation's interface.

A step (Bender and Koschier 2017, Algorithm 1; IISPH has no divergence stage):

    forces       a = g + wave + viscosity + sponge;   v* = v + dt a
    density      pressure solve: v* -> v with rho_hat(x + dt v) = 1 to the tolerance
    drift        x += dt v, no particle coming closer than the clearance to a solid (walls.py)
    neighbours   sort by cell, bin, neighbour lists
    density      rho_hat and alpha at the new positions
    divergence   divergence-free solve on v (DFSPH)
    state check  max speed, non-finite or escaped particles

so that between steps positions, neighbourhoods, densities and velocities agree; the
outputs, ``health()`` and ``stable_dt()`` read that state. All data stay on the device;
a step ends with one small read of its counters (iterations, state check). Where the
device supports it (CUDA with conditional graphs) the step is captured once as a graph and
replayed; the step length and time are read by the kernels from a device array.
"""

from __future__ import annotations

import contextlib
import math

import numpy as np
import warp as wp

from .. import reduce
from ..body_force import clock_values, gravity_vector, peak_wave_acceleration, sponge_table
from ..errors import UserError
from ..geometry import solid_distance
from ..solvers import Problem
from ..waves import load_waves
from ..waves.forcing import upload_waves
from .boundary import make_boundary, sample_solids
from .density import FACTOR_EPSILON, compute_density
from .loads import BodyLoads
from .forces import morris_coefficient, nonpressure_acceleration
from .integration import (
    BAD_PARTICLE, CLOCK_SIZE, N_COUNTERS, NONFINITE, OUTSIDE, REPORT_COMPRESSION, REPORT_COUNTERS, REPORT_ITERATIONS,
    REPORT_OVERFLOW, REPORT_SPEED, WALL_CONTACTS, kick, measure_state, write_report,
)  # fmt: skip
from .kernels import lattice_volume, make_kernel
from .neighbours import MAX_PARTICLES, Neighbours, UniformGrid
from .particles import Fluid
from .pressure import DENSITY, DIVERGENCE, NOMINAL, PressureSolver
from .sampling import GridSampler, accumulate_pressure, particle_pressures
from .seeding import seed_fluid
from .walls import CLEARANCE, drift_clear_of_solids, make_solids

# Fewest neighbours (fluid and boundary) for the divergence solve to act on a particle:
# SPlisHSPlasH's 20 in 3D, about 75 % of the lattice's 26; in 2D the same share of the
# 20 that R = 2.5 spacings gives.
MIN_NEIGHBOURS = {2: 15, 3: 20}
# The time step also follows the density solve's iterations to the unscaled tolerance
# (SPlisHSPlasH's "CFL - p" method; pressure.py scales the tolerance to the step):
# shortened by SHRINK after a step that needed more than MANY, lengthened by GROW after
# one that needed fewer than FEW, halved after one that stopped at the iteration limit
# unconverged; the CFL and force steps stay the upper bound.
ITERATIONS_MANY, ITERATIONS_FEW = 10, 5
SHRINK, GROW, UNCONVERGED = 0.9, 1.1, 0.5
FORCE_FACTOR = 0.25  # dt <= 0.25 sqrt(h / a), h = R / 2 (Monaghan 1992)
# health(): a mean density error this many times the tolerance, and never below 1 %, is a blow-up
DENSITY_ERROR_FACTOR = 10.0
DENSITY_ERROR_FLOOR = 0.01


class SphSolver:
    """Incompressible SPH for one case.

    Args:
        case: the validated ``Case``.
        device: Warp device.
        capture: capture the step as a graph; None (default) does so on CUDA devices with
            conditional graph support. CPU capture works too (tests use it).
    """

    def __init__(self, case, device, capture=None):
        spec = case.spec
        dom = spec.domain
        self.case = case
        self.device = wp.get_device(device)
        self.dimensions = dom.dimensions
        self.spacing = float(case.sph_spacing)
        self.rest_density = float(spec.water.density)
        self.gravity = float(dom.gravity)
        self.time = 0.0
        self.step_index = 0
        self.max_speed = math.nan
        self._dt_solver = math.inf  # the iteration-controlled bound on the step (s)
        self._dt_proposed = math.inf
        self.timings = None  # {phase: [ms, ...]} while profiling (bench.py); steps then run uncaptured

        self.kernel = make_kernel(self.spacing, self.dimensions)
        self.radius = self.kernel.radius
        self.fluid_volume = lattice_volume(self.kernel, self.spacing, self.dimensions, self.device)
        positions, velocities, depths = seed_fluid(case, self.spacing)
        if len(positions) == 0:
            raise UserError(f"the case holds no water for the SPH backend: no particle at spacing {self.spacing:g} m "
                            "fits in the water at t = 0 (still water, [[column]], [[solitary]]) outside the bed and "
                            "blocks; `gridwaves check` says why, or make sph.spacing smaller")  # fmt: skip
        if len(positions) > MAX_PARTICLES:
            raise UserError(f"the case seeds {len(positions):,} fluid particles, more than the SPH backend's "
                            f"{MAX_PARTICLES:,} (its neighbour lists are indexed in 32 bits): set a larger "
                            f"sph.spacing (now {self.spacing:g} m)")  # fmt: skip
        # hydrostatic start: kappa = rho0 p / rho^2 = g depth at rest density
        self.fluid = Fluid(positions, velocities, self.gravity * depths, self.device)
        n = self.fluid.count

        extents = (dom.length, dom.width if self.dimensions == 3 else 0.0, dom.height)
        self.lower = wp.vec3(0.0, 0.0, 0.0)
        self.upper = wp.vec3(*extents)
        margin = self.radius  # the boundary layers reach less than R outside the box
        grid_args = ([-margin] * 3, [e + margin for e in extents], self.radius, self.dimensions)
        samples, scale = sample_solids(case, self.spacing)
        self.boundary_grid = UniformGrid(*grid_args, capacity=len(samples), device=self.device)
        self.boundary = make_boundary(samples, scale, self.spacing, self.dimensions, self.kernel, self.fluid_volume,
                                      self.boundary_grid, self.device)  # fmt: skip
        self.fluid_grid = UniformGrid(*grid_args, capacity=n, device=self.device)
        self.neighbours = Neighbours(n, self.dimensions, self.device)

        self.solids = make_solids(case, self.device)
        self.clearance = CLEARANCE * self.spacing
        self.normal_step = 0.01 * self.spacing
        self.waves = tuple(load_waves(case))
        self.wave_table = upload_waves(self.waves, self.device)
        self.sponges = sponge_table(case, self.device)
        self.plane = wp.vec3(1.0, 0.0 if self.dimensions == 2 else 1.0, 1.0)
        self.clock = wp.zeros(CLOCK_SIZE, dtype=float, device=self.device)
        self._clock_host = wp.zeros(CLOCK_SIZE, dtype=float, device="cpu", pinned=self.device.is_cuda)
        self._dt_previous = math.inf

        self.body_loads = None
        self.pressure_solver = PressureSolver(
            spec.sph.solver, self.fluid, self.neighbours.lists, self.boundary, self.kernel, self.fluid_volume,
            self.clock, spec.sph, spec.time.max_dt, MIN_NEIGHBOURS[self.dimensions], gravity_vector(self.case),
            self.device,
        )  # fmt: skip
        self.factor_floor = FACTOR_EPSILON / self.spacing**2
        self.density_error_limit = max(DENSITY_ERROR_FACTOR * spec.sph.density_tolerance, DENSITY_ERROR_FLOOR)

        self._max_speed = wp.zeros(1, dtype=float, device=self.device)
        self._counters = wp.zeros(N_COUNTERS, dtype=int, device=self.device)
        self._compression_sum = wp.zeros(1, dtype=wp.float64, device=self.device)
        size = REPORT_ITERATIONS + self.pressure_solver.iterations.shape[0]
        self._report = wp.zeros(size, dtype=wp.float64, device=self.device)
        self._report_host = wp.zeros(size, dtype=wp.float64, device="cpu", pinned=self.device.is_cuda)
        # the divergence solve's expansion comes with the density (density.py); IISPH has none
        self._divergence = int(spec.sph.solver == "dfsph")
        self._pressure = wp.zeros(n, dtype=float, device=self.device)
        self._pressure_elapsed = 0.0  # s of steps in fluid.pressure_sum
        self._sampled = None  # _device_fields of the state at hand (velocity and pressure share one sampling)

        nx, ny, nz = dom.shape
        h = dom.cell_size
        xs, zs = (np.arange(nx) + 0.5) * h, (np.arange(nz) + 0.5) * h
        ys = (np.arange(ny) + 0.5) * h if self.dimensions == 3 else np.zeros(1)
        X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
        self.sampler = GridSampler(case, solid_distance(case, X, Y, Z) < 0.0, self.device)

        # the state between steps: sorted, binned, with neighbourhoods and densities
        self._update_neighbourhoods()
        self._compute_density()
        self._measure()

        self._graphs = {}
        if capture is None:
            capture = self.device.is_cuda and wp.is_mempool_enabled(self.device) and wp.is_conditional_graph_supported()
        if capture:
            self._capture()

    @property
    def captured(self):
        """Whether steps run as captured graphs."""
        return bool(self._graphs)

    def _capture(self):
        """Record the step as graphs (nothing runs until one is launched). A step moves the
        sorted state to the fluid's other set of arrays (particles.py), so there is one
        graph for each set, keyed by the address of the positions it starts from."""
        self._graphs = {}
        for _ in range(2):
            start = self.fluid.x.ptr
            with wp.ScopedCapture(device=self.device) as cap:
                self._advance()
            self._graphs[start] = cap.graph

    # ---- the step ---------------------------------------------------------------

    def step(self, dt):
        """Advance by dt (s); returns {"iterations", "divergence_iterations"}."""
        self._set_clock(dt)
        if self._graphs and self.timings is None:
            wp.capture_launch(self._graphs[self.fluid.x.ptr])
            self.fluid.swap()  # as the graph's reorder did on the device
        else:  # per-phase timing needs the phases launched one by one
            self._advance()
        self.time += dt
        self.step_index += 1
        self._pressure_elapsed += dt
        self._sampled = None
        iterations = self._read_counters()
        n = int(iterations[DENSITY + NOMINAL])  # to the unscaled tolerance (pressure.py)
        if n >= self.pressure_solver.max_iterations:
            self._dt_solver = UNCONVERGED * dt
        elif n > ITERATIONS_MANY:
            self._dt_solver = SHRINK * dt
        elif n < ITERATIONS_FEW:
            self._dt_solver = GROW * self._dt_proposed
        else:
            self._dt_solver = self._dt_proposed
        return {
            "iterations": int(iterations[DENSITY]),
            "divergence_iterations": int(iterations[DIVERGENCE]),
            "wall_contacts": int(self._state_counters[WALL_CONTACTS]),
        }

    def _set_clock(self, dt):
        """dt, the time, the share of the existing compression this step removes (a step
        shorter than the driver's full step, the stable one within time.max_dt, removes
        its share only) and the warm-start factor, in the pinned host clock that the step
        copies to the device as it begins."""
        full = min(self._dt_proposed, self.case.spec.time.max_dt)
        correction = min(1.0, dt / full)
        warm = min(1.0, (self._dt_previous / dt) ** 2)
        self._clock_host.numpy()[:] = clock_values(dt, self.time, correction, warm)
        self._dt_previous = dt

    def _advance(self):
        f = self.fluid
        # the step (and its graph) holds both host-device copies: no API calls of their own between steps
        wp.copy(self.clock, self._clock_host)
        self._counters.zero_()
        with self._phase("forces"):
            self._accelerate()
            wp.launch(kick, dim=f.count, inputs=[f.v, f.accel, self.clock], device=self.device)
        with self._phase("pressure"):
            self.pressure_solver.correct_density()
        with self._phase("integration"):
            wp.launch(drift_clear_of_solids, dim=f.count,
                      inputs=[f.x, f.v, self.solids, self.clock, self.clearance, self.normal_step, self._counters],
                      device=self.device)  # fmt: skip
        with self._phase("neighbours"):
            self._update_neighbourhoods()
        with self._phase("pressure"):
            self._compute_density()
            self.pressure_solver.correct_divergence()
        with self._phase("integration"):
            self._check_state()
            wp.launch(accumulate_pressure, dim=f.count,
                      inputs=[f.density, f.kappa, f.kappa_div, self.rest_density, self.clock, f.pressure_sum],
                      device=self.device)  # fmt: skip

    def _accelerate(self):
        f = self.fluid
        wp.launch(
            nonpressure_acceleration,
            dim=f.count,
            inputs=[f.xp, f.v, f.z0, self.neighbours.lists, self.fluid_volume, self.kernel, self.wave_table,
                    self.clock, gravity_vector(self.case), self.plane, float(self.case.spec.sph.viscosity),
                    float(morris_coefficient(self.case)), self.sponges, f.accel],  # fmt: skip
            device=self.device,
        )

    def _update_neighbourhoods(self):
        f = self.fluid
        self.fluid_grid.sort(f.x, f.count)
        f.reorder(self.fluid_grid.order)
        self.fluid_grid.bin(f.count)
        self.neighbours.build(f.xp, self.fluid_grid, self.boundary.xv, self.boundary_grid, self.radius)

    def _compute_density(self):
        f = self.fluid
        weight = self.pressure_solver.walls.weight
        weight.zero_()
        wp.launch(
            compute_density,
            dim=f.count,
            inputs=[f.xp, f.v, self.neighbours.lists, self.fluid_volume, self.boundary, self.kernel, self.factor_floor,
                    self.clock, self._divergence, f.density, f.factor, f.compression, f.expansion,
                    weight],  # fmt: skip
            device=self.device,
        )
        self._compression_sum.zero_()
        reduce.total(f.compression, self._compression_sum)

    def _check_state(self):
        """The state check and the step's report (integration.py), copied to the host."""
        f = self.fluid
        wp.launch(measure_state, dim=f.count, inputs=[f.x, f.v, self.lower, self.upper, self._counters],
                  device=self.device)  # fmt: skip
        self._max_speed.zero_()
        reduce.max_norm(f.v, self._max_speed)
        wp.launch(write_report, dim=1,
                  inputs=[self._max_speed, self._compression_sum, self.neighbours.lists.overflow, self._counters,
                          self.pressure_solver.iterations, self._report], device=self.device)  # fmt: skip
        wp.copy(self._report_host, self._report)

    def _measure(self):
        """Check the state as a step ends, outside a step (at the start, or after the state
        was set from outside)."""
        self._counters.zero_()
        self._check_state()
        self._read_counters()

    def _read_counters(self):
        """The one read-back of a step: iterations, state check, density error."""
        wp.synchronize_device(self.device)
        report = self._report_host.numpy()
        self.max_speed = float(report[REPORT_SPEED])
        self._state_counters = report[REPORT_COUNTERS:REPORT_COUNTERS + N_COUNTERS].astype(np.int64)
        self._overflow = bool(report[REPORT_OVERFLOW])
        self.density_error = float(report[REPORT_COMPRESSION]) / self.fluid.count
        return report[REPORT_ITERATIONS:].astype(np.int64)

    @contextlib.contextmanager
    def _phase(self, name):
        if self.timings is None:
            yield
            return
        with wp.ScopedTimer(name, print=False, synchronize=True) as timer:
            yield
        self.timings.setdefault(name, []).append(timer.elapsed)

    # ---- the driver's interface ----------------------------------------------------

    def stable_dt(self):
        """Largest step (s): one that moves no particle more than ``time.cfl`` spacings,
        the root of v dt + a dt^2 / 2 = cfl s with the largest speed v and the largest body
        acceleration a (gravity plus the wave peaks); the force step 0.25 sqrt(h / a) with
        the smoothing length h = R / 2 (Monaghan 1992); within Morris viscosity's diffusion
        limit 0.125 R^2 / nu; and within the bound the density solve's iterations set
        (ITERATIONS_MANY above)."""
        spec = self.case.spec
        advance = spec.time.cfl * self.spacing
        accel = self.gravity + peak_wave_acceleration(self.waves)
        v = self.max_speed if math.isfinite(self.max_speed) else 0.0
        dt = 2.0 * advance / (v + math.sqrt(v * v + 2.0 * accel * advance))
        dt = min(dt, FORCE_FACTOR * math.sqrt(0.5 * self.radius / accel))
        nu = spec.water.viscosity
        if nu > 0.0:
            dt = min(dt, 0.125 * self.radius**2 / nu)
        self._dt_proposed = min(dt, self._dt_solver)
        return self._dt_proposed

    def health(self):
        """A ``Problem`` when the state went bad, else None."""
        counters = self._state_counters
        bad = int(counters[BAD_PARTICLE])
        if counters[NONFINITE]:
            return Problem(f"{int(counters[NONFINITE])} particle(s) with a NaN or Inf position or velocity",
                           self._location(bad))  # fmt: skip
        if counters[OUTSIDE]:
            return Problem(f"{int(counters[OUTSIDE])} particle(s) left the domain", self._location(bad))
        limit = self.case.spec.output.max_speed
        if self.max_speed > limit:
            return Problem(f"speed {self.max_speed:.3g} m/s exceeds output.max_speed = {limit} m/s",
                           self._fastest())  # fmt: skip
        if self.density_error > self.density_error_limit:
            return Problem(f"mean density error {100 * self.density_error:.3g} % exceeds "
                           f"{100 * self.density_error_limit:.3g} %")  # fmt: skip
        if self._overflow:
            return Problem("a particle has more neighbours than its list holds (the fluid is compressed)")
        return None

    def _location(self, i):
        return tuple(float(c) for c in self.fluid.x.numpy()[i])

    def _fastest(self):
        v = self.fluid.v.numpy()
        return self._location(int(np.argmax(np.einsum("ij,ij->i", v, v))))

    def _particle_pressures(self):
        """self._pressure = each particle's mean pressure over the frame's steps (Pa)."""
        f = self.fluid
        wp.launch(particle_pressures, dim=f.count,
                  inputs=[f.density, f.kappa, f.kappa_div, self.rest_density, f.pressure_sum, self._pressure_elapsed,
                          self._pressure], device=self.device)  # fmt: skip
        return self._pressure

    def _sample_grid(self):
        f = self.fluid
        pressure = self._particle_pressures()
        return self.sampler.fields(f.x, f.v, pressure, self.fluid_grid.grid, self.fluid_volume, self.kernel)

    def state(self):
        """Everything the next step reads, as host arrays: restoring it on the CPU replays
        the same steps bit for bit. The particles are saved in their sorted order (a step
        reads them in that order); densities, factors and neighbourhoods follow from them."""
        f = self.fluid
        out = {"time": self.time, "step_index": self.step_index, "dt_solver": self._dt_solver,
               "dt_proposed": self._dt_proposed, "dt_previous": self._dt_previous,
               "pressure_elapsed": self._pressure_elapsed}  # fmt: skip
        for name in Fluid.SAVED:
            out[name] = getattr(f, name).numpy().copy()
        return out

    def restore(self, state):
        """Put back a ``state()`` and rebuild what a step leaves behind: the cell ranges and
        lists (sorting particles already in cell order keeps their order), the densities and
        the state check. A full list flagged by the step being retried is cleared."""
        f = self.fluid
        for name in Fluid.SAVED:
            getattr(f, name).assign(state[name])
        self.time = float(state["time"])
        self.step_index = int(state["step_index"])
        self._dt_solver = float(state["dt_solver"])
        self._dt_proposed = float(state["dt_proposed"])
        self._dt_previous = float(state["dt_previous"])
        self._pressure_elapsed = float(state["pressure_elapsed"])
        self._sampled = None
        self.neighbours.lists.overflow.zero_()
        self._update_neighbourhoods()
        self._compute_density()
        self._measure()

    def set_waves(self, waves):
        """Use ``waves`` (resolved gridwaves.waves.Wave objects) from the next step on."""
        self.waves = tuple(waves)
        self.wave_table = upload_waves(self.waves, self.device)
        if self._graphs:  # the graphs hold the old table's arrays
            self._capture()

    def indicator(self):
        """0.5 - colour field at the cell centres, (nx, ny, nz)."""
        colour, _, _ = self._sample_grid()
        return (0.5 - colour).astype(np.float32)

    def indicator_columns(self, xy, on_device=False):
        """0.5 - colour field along the vertical lines through xy (n, 2): (n, nz)."""
        f = self.fluid
        return self.sampler.column_indicator(xy, f.x, f.v, self._pressure, self.fluid_grid.grid, self.fluid_volume,
                                             self.kernel, on_device)  # fmt: skip

    def velocity(self, on_device=False):
        """(u, v, w) at the cell centres, NaN in air and solids (m/s)."""
        if on_device:
            return self._device_fields()[:3]
        _, vel, _ = self._sample_grid()
        return vel[..., 0], vel[..., 1], vel[..., 2]

    def pressure(self, on_device=False):
        """Pressure at the cell centres (Pa), the mean over the steps since ``start_frame()``:
        0 in air, NaN in solids."""
        if on_device:
            return self._device_fields()[3]
        return self._sample_grid()[2]

    def _device_fields(self):
        if self._sampled is None:
            f = self.fluid
            self._sampled = self.sampler.device_fields(f.x, f.v, self._particle_pressures(), self.fluid_grid.grid,
                                                       self.fluid_volume, self.kernel)  # fmt: skip
        return self._sampled

    def obstacle_loads(self, on_device=False):
        """(bodies, 2, 3): the force (N) and moment (N m) of the water on each body in the last
        step (``gridwaves.loads``)."""
        if self.body_loads is None:  # its samples are found once, on first use
            self.body_loads = BodyLoads(self.case, self.boundary, self.device)
        ps = self.pressure_solver
        return self.body_loads.measure(self.fluid, ps.lists, ps.walls.weight, self.kernel, ps.gravity,
                                       self.rest_density * self.fluid_volume, on_device)  # fmt: skip

    def start_frame(self):
        """Begin the next frame's mean pressure."""
        self.fluid.pressure_sum.zero_()
        self._pressure_elapsed = 0.0
        self._sampled = None

    def particles(self):
        """Positions and velocities, (N, 3) in the particles' initial order, and their
        persistent ids (N,): a particle keeps its id for the whole run."""
        ident = self.fluid.ident.numpy()
        order = np.argsort(ident)
        return {"position": self.fluid.x.numpy()[order], "velocity": self.fluid.v.numpy()[order], "id": ident[order]}

    def particle_pressure(self):
        """Mean pressure (Pa) of each particle over the frame's steps, in the particles' initial order."""
        return self._particle_pressures().numpy()[np.argsort(self.fluid.ident.numpy())]

    def diagnostics(self):
        """water_volume: sum m / max(rho, rho0) (m^3, m^2 per m in 2D), kinetic energy
        (J, J/m in 2D), max_speed (m/s), particle_count, density_error (mean max(rho/rho0 - 1, 0))."""
        f = self.fluid
        v = f.v.numpy().astype(np.float64)
        density = f.density.numpy().astype(np.float64)
        mass = self.rest_density * self.fluid_volume
        return {
            "water_volume": float(np.sum(self.fluid_volume / np.maximum(density, 1.0))),
            "kinetic_energy": float(0.5 * mass * np.sum(v * v)),
            "max_speed": self.max_speed,
            "particle_count": f.count,
            "density_error": self.density_error,
        }
