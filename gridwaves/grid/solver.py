"""The FLIP/level-set solver: one step is a short list of named phases.

    [narrow band: resample particles, advect the deep water]   narrow_band.NarrowBand
    sort particles by cell
    particles -> faces (velocity, rest height),         transfer.particles_to_faces
      with the body forces: gravity, waves, sponges     forces.forced
    level set from the particles, redistanced           levelset.LevelSet.build
    pressure projection (ghost fluid, solid weights)    pressure.*, multigrid / amg
    extrapolate into the air, free slip at solids       extrapolation, boundaries
    faces -> particles (FLIP/PIC blend or APIC),        advection.advance_particles
      advected (RK2), pushed out of solids, max speed
    spread packed particles apart                       density.*

Units: SI. Time step from ``stable_dt``: dt = cfl dx / (u_max + sqrt(dx a_max)), with
a_max gravity plus the peak wave acceleration (Bridson, "Fluid Simulation for Computer
Graphics", 2nd ed., section 3.2).
"""

from __future__ import annotations

import contextlib
import math
import time as _time

import numpy as np
import warp as wp

from .. import reduce
from ..body_force import clock_values, gravity_vector, peak_wave_acceleration, sponge_table
from ..solvers import Problem
from ..waves import load_waves
from ..waves.forcing import upload_waves
from . import amg
from . import state as carried_state
from .advection import LEFT_DOMAIN, NONFINITE, TOO_FAST, advance_particles
from .boundaries import constrain_velocity_kernel, upload_solids
from .density import NO_FLOOR, DensityCorrection, displace_particles
from .extent import GROWTH_EVERY, grown_top, initial_top
from .extrapolation import LAYERS as EXTRAPOLATION_LAYERS
from .extrapolation import extrapolate, valid_where_mass
from .forces import add_body_forces
from .layout import make_grid
from .loads import BodyLoads
from .levelset import LevelSet
from .multigrid import MultigridPCG
from .narrow_band import NarrowBand, advect_faces, fill_faces_without_particles, merge_level_sets, narrow_band_choice
from .particles import ParticleSet, band_seed_cells, initial_cells, seed_particles
from .pressure import accumulate_pressure, build_system, divergence_rhs, mark_active, subtract_gradient
from .sampling import sample_columns, water_integrands, water_pressure, water_velocity
from .tiles import ActiveTiles
from .transfer import faces, keep_extrapolated, particles_to_faces

# The particles pack over seconds, not steps: correcting their density every few steps
# keeps the volume (tests/physics/test_grid_long_run.py) at a fraction of the cost.
DENSITY_EVERY = 4
# Its solve stops at this relative residual, not the pressure's: the correction is a
# relaxation (density.RELAXATION) of errors beyond density.TOLERATED, which a residual of
# 1e-2 leaves unchanged, and the potential it warm-starts from is last correction's.
DENSITY_TOLERANCE = 1.0e-2
# Particle radius of the Zhu-Bridson level set, in cells: calibrated so that a still pool
# seeded 2^dim per cell puts phi = 0 at its true surface (tests/physics/test_grid_rest.py).
PARTICLE_RADIUS = {2: 0.457, 3: 0.46}
PHASES = ("narrow_band", "sort", "transfer", "forces", "level_set", "pressure", "extrapolate", "advect", "density")


class FlipSolver:
    """FLIP/level-set free-surface solver on a MAC grid (2D or 3D), on any Warp device.

    Args:
        case: the validated Case.
        device: a Warp device.
        top: cells of the box's height to store at the start (default: the water's reach,
            ``extent.initial_top``); the solver stores more as the water rises.
    """

    backend = "grid"

    def __init__(self, case, device, top=None):
        spec = case.spec
        dom = spec.domain
        self.case = case
        self.device = device
        self.dim = dom.dimensions
        self.dx = dom.cell_size
        self.rho = spec.water.density
        self.gravity = dom.gravity
        self.cfl = spec.time.cfl
        self.max_speed_bound = spec.output.max_speed
        gs = spec.grid
        self.flip_ratio = gs.flip_ratio
        self.apic = gs.transfer == "apic"
        self.tolerance = gs.tolerance
        self.max_iterations = gs.max_iterations
        solver = gs.pressure_solver
        if solver == "auto":
            # Measured on the 2-core CPU machine, the Warp MGPCG on the CPU device beat
            # scipy + pyamg at every size tried (pyamg's setup dominates each step).
            solver = "mgpcg"
        self.pressure_solver = solver
        self.narrow_band, self.narrow_band_reason = narrow_band_choice(case)
        self.time = 0.0
        self.step_index = 0
        self.last_dt = 0.0
        self._pressure_elapsed = 0.0  # s of steps in pressure_sum
        self.timing = False
        self.phase_seconds = {name: [] for name in PHASES}
        ppc = case.particles_per_cell
        self.particle_volume = dom.cell_size**self.dim / ppc
        self.radius = PARTICLE_RADIUS[self.dim] * dom.cell_size * (2**self.dim / ppc) ** (1.0 / self.dim)
        self.per_cell = float(ppc)

        # the box, whose walls and top keep the particles, and the part of its height stored (extent.py)
        self.box_shape = dom.shape
        margin = 0.01 * dom.cell_size
        L = (dom.shape[0] * dom.cell_size, dom.shape[1] * dom.cell_size, dom.shape[2] * dom.cell_size)
        self.box_lo = wp.vec3(margin, 0.5 * dom.cell_size if self.dim == 2 else margin, margin)
        self.box_hi = wp.vec3(L[0] - margin, 0.5 * dom.cell_size if self.dim == 2 else L[1] - margin, L[2] - margin)
        self.waves = load_waves(case)
        self.peak_wave_acceleration = peak_wave_acceleration(self.waves)
        self.gravity_vector = gravity_vector(case)
        self.last_iterations = 0
        self.last_residual = 0.0
        self._waves_generation = 0
        self.flip_particles = None

        with wp.ScopedDevice(device):
            self.wave_table = upload_waves(self.waves, device)
            self.sponges = sponge_table(case, device)
            self.flags = wp.zeros(3, dtype=wp.int32, device=device)
            self.offender = wp.zeros(3, dtype=wp.int32, device=device)
            self.speed = wp.zeros(2, dtype=float, device=device)  # the largest particle speed and height
            self.clock = wp.zeros(2, dtype=float, device=device)  # the body force's clock, [dt, time]
            self._allocate(initial_top(case) if top is None else min(int(top), dom.shape[2]))
            g = self.grid
            seeded = deep = None
            if self.narrow_band:  # particles only in the band: the grid carries the deep water from the start
                seeded, deep = band_seed_cells(initial_cells(case, g, self.nodes.numpy()), gs.band_cells)
            x, v, z0 = seed_particles(case, g, case.particles_per_cell, seeded)
            self.flip_particles = ParticleSet(x, v, z0, g, device, apic=self.apic)
            self.speed.assign(np.array([0.0, x[:, 2].max() if len(x) else 0.0], dtype=np.float32))
            # the state at t = 0: faces and level set from the seeded particles (and in
            # narrow-band mode the deep water, from the case)
            if self.band is not None:
                self.band.start(case, deep)
            self.flip_particles.sort_by_cell()
            self._particles_to_faces()
            merge = self._merge_deep_level_set if self.band is not None else None
            self.levelset.build(self.flip_particles, self.radius, self.per_cell, merge)
            if self.band is not None:
                wp.copy(self.band.phi, self.levelset.phi)
                self.band.resample(self.flip_particles, self.levelset.phi, self.nodes, self.vel, 0)
                self.flip_particles.fit()
                self.flip_particles.sort_by_cell()
                self._particles_to_faces()
                self.band.keep_volume(self.levelset.phi, self.nodes, self.rhs)
                self.band.keep_share(self.flip_particles, self.levelset.phi, self.nodes)
            self._measure_speed()

    def _allocate(self, top):
        """The grid arrays for the box's lowest ``top`` cells (extent.py), the solids in them
        and the recorded graphs' slate cleared; what the arrays hold is the caller's to set."""
        case, device = self.case, self.device
        dom, gs = case.spec.domain, case.spec.grid
        ppc = case.particles_per_cell
        nx, ny, _ = dom.shape
        self._graphs = {}  # first: a recorded graph holds the old arrays
        self.top = int(top)
        self.grid = g = make_grid((nx, ny, self.top), dom.cell_size, dom.dimensions)
        self.shape = (g.nx, g.ny, g.nz)
        self.nodes, self.weights, self.solid, self.closed = upload_solids(case, g, device)
        face_shapes = [(g.nx + 1, g.ny, g.nz), (g.nx, g.ny + 1, g.nz), (g.nx, g.ny, g.nz + 1)]
        zeros = lambda s, t=float: wp.zeros(s, dtype=t, device=device)  # noqa: E731
        self.vel = [zeros(s) for s in face_shapes]
        self.vel_old = [zeros(s) for s in face_shapes]
        self.mass = [zeros(s) for s in face_shapes]
        self.rest = [zeros(s) for s in face_shapes]
        self.valid = [zeros(s, wp.int8) for s in face_shapes]
        self._faces = [faces(*a) for a in zip(self.vel, self.mass, self.rest, self.vel_old, self.valid)]
        self._scratch = [zeros(s) for s in face_shapes]
        self._valid_scratch = [zeros(s, wp.int8) for s in face_shapes]
        self.tiles = ActiveTiles(g, device)  # the cells near the surface, flagged at each step's start
        self.levelset = LevelSet(g, gs.band_cells + 2, device, self.tiles, self.closed, self.solid)
        self.active = zeros(self.shape, wp.int8)
        self.diag, self.cx, self.cy, self.cz, self.rhs, self.q = (zeros(self.shape) for _ in range(6))
        self.density_correction = DensityCorrection(g, ppc, device, self.tiles, band=self.narrow_band)
        self.pressure_sum = zeros(self.shape)  # integral of p over the frame's steps (Pa s)
        self.mg = MultigridPCG(g, device) if self.pressure_solver == "mgpcg" else None
        if self.narrow_band:
            old = getattr(self, "band", None)  # set after the tiles it reads: the state groups name them there
            share = old.share if old is not None else None
            self.band = NarrowBand(g, gs.band_cells, ppc, case.spec.seed, device, self.tiles, dom.shape[2])
            if share is not None:
                self.band.share = share
        else:
            self.band = None
        if self.flip_particles is not None:
            self.flip_particles.regrid(g)
        self._out = None
        self._mean_pressure = None
        self.body_loads = None
        self._columns = None

    def grow(self, top):
        """Store the box up to ``top`` cells: the carried state put back into taller arrays,
        the new cells taking the air of the old top ones (extent.py)."""
        state = carried_state.save(self)
        with wp.ScopedDevice(self.device):
            self._allocate(top)
            carried_state.load(self, carried_state.extended(state, top))

    # ---- phases --------------------------------------------------------------------

    @contextlib.contextmanager
    def _phase(self, name):
        if not self.timing:
            yield
            return
        wp.synchronize_device(self.device)
        t0 = _time.perf_counter()
        yield
        wp.synchronize_device(self.device)
        self._step_seconds[name] = self._step_seconds.get(name, 0.0) + _time.perf_counter() - t0

    def _launch(self, kernel, dim, inputs):
        wp.launch(kernel, dim=dim, inputs=inputs, device=self.device)

    def _components(self):
        return (0, 1, 2) if self.dim == 3 else (0, 2)

    def _forces_in_transfer(self):
        # the narrow band fills faces after the gather: its forces come after that
        return self.band is None

    def _particles_to_faces(self, with_forces=False):
        """P2G: velocity, mass and rest height of every face, with the body forces if asked
        (then vel_old and valid too: the velocity before the force, and where it has mass)."""
        pt = self.flip_particles
        g = self.grid
        cells = (g.nx + 1, g.ny + 1 if self.dim == 3 else 1, g.nz + 1)
        self.tiles.flag_reached(pt.cell_start, pt.cell_end)
        self._launch(particles_to_faces, cells,
                     [g, int(self.apic), pt.x, pt.v, pt.z0, *pt.c, pt.cell_start, pt.cell_end, int(with_forces),
                      self.clock, self.gravity_vector, self.wave_table, self.sponges, self.tiles.tiling,
                      self.tiles.reached, *self._faces])  # fmt: skip
        if self.band is not None:
            for c in self._components():
                self._launch(fill_faces_without_particles, self.vel[c].shape,
                             [g, c, self.band.phi, self.band.deep, self.per_cell, self.mass[c], self.band.faces[c],
                              self.band.displacement, self.vel[c], self.rest[c]])  # fmt: skip

    def _advance_deep_water(self):
        """Narrow band, at the start of a step: the grid carries the deep water by the last step's flow."""
        band = self.band
        dt = self.last_dt
        u, v, w = self.vel
        band.resample(self.flip_particles, self.levelset.phi, self.nodes, self.vel, self.step_index)
        self.flip_particles.sort_by_cell()
        for c in self._components():
            self._launch(advect_faces, self.vel[c].shape, [self.grid, c, dt, u, v, w, self.vel[c], band.faces[c]])
        band.advect_level_set(dt, self.vel, self.levelset.phi)
        band.advect_displacement(dt, self.vel)
        band.finish_displacement(dt, self.vel, self.flip_particles)

    def _merge_deep_level_set(self, phi):
        self._launch(merge_level_sets, phi.shape, [self.grid, self.band.phi, phi])

    def _add_body_forces(self):
        for c in self._components():
            self._launch(add_body_forces, self.vel[c].shape,
                         [self.grid, c, self.clock, self.gravity_vector, self.wave_table, self.sponges,
                          self.mass[c], self.rest[c], self.vel[c]])  # fmt: skip

    def _build_pressure_system(self):
        g = self.grid
        wu, wv, ww = self.weights
        u, v, w = self.vel
        self._launch(mark_active, self.shape, [g, self.levelset.phi, wu, wv, ww, self.active])
        self._launch(build_system, self.shape,
                     [g, self.levelset.phi, self.active, wu, wv, ww, self.diag, self.cx, self.cy, self.cz])  # fmt: skip
        self._launch(divergence_rhs, self.shape, [g, self.active, wu, wv, ww, u, v, w, self.rhs])
        if self.mg is not None:
            self.mg.set_matrix(self.diag, self.cx, self.cy, self.cz)

    def _solve(self, x, tolerance=None):
        """Solve this step's pressure matrix for x (warm-started from it) against self.rhs to
        ``tolerance`` (default: the pressure's); returns (iterations, relative residual)."""
        tolerance = self.tolerance if tolerance is None else tolerance
        if self.mg is not None:
            return self.mg.solve(self.rhs, x, tolerance, self.max_iterations)
        q, its, rel = amg.solve(self.diag.numpy(), self.cx.numpy(), self.cy.numpy(), self.cz.numpy(),
                                self.rhs.numpy(), x.numpy(), tolerance, self.max_iterations)  # fmt: skip
        x.assign(q)
        return its, rel

    def _subtract_gradient(self, q, faces, valid, active=None):
        """faces -= grad q on the face grids (ghost-fluid at the surface), marking valid faces;
        ``active``: the unknowns of q (default: the pressure's)."""
        active = self.active if active is None else active
        for c in self._components():
            self._launch(subtract_gradient, faces[c].shape,
                         [self.grid, c, self.levelset.phi, active, self.weights[c], q, faces[c], valid[c]])

    def _solve_pressure(self):
        self.last_iterations, self.last_residual = self._solve(self.q)

    def _subtract_pressure_gradient(self):
        self._subtract_gradient(self.q, self.vel, self.valid)

    def _extrapolate_and_constrain(self):
        for c in self._components():
            extrapolate(self.grid, c, self.vel[c], self.valid[c], self._scratch[c], self._valid_scratch[c],
                        EXTRAPOLATION_LAYERS, self.tiles)  # fmt: skip
        u, v, w = self.vel
        for c in self._components():
            wp.copy(self._scratch[c], self.vel[c])
        for c in self._components():
            # reads the unconstrained copies, writes the closed faces of component c
            self._launch(constrain_velocity_kernel, self.vel[c].shape,
                         [self.grid, c, self.weights[c], self.nodes, self._scratch[0], self._scratch[1],
                          self._scratch[2], self.vel[c]])  # fmt: skip

    def _advance_particles(self, dt):
        """G2P, advection, the blow-up checks and the largest speed, one pass (advection.py)."""
        pt = self.flip_particles
        self.flags.zero_()
        self.offender.zero_()
        self.speed.zero_()
        if pt.count == 0:
            return
        blocks, chunk = reduce.chunks(pt.count)
        wp.launch_tiled(advance_particles, dim=[blocks],
                        inputs=[self.grid, chunk, pt.count, dt, self.flip_ratio, int(self.apic), *self.vel,
                                *self.vel_old, self.nodes, self.box_lo, self.box_hi, self.max_speed_bound, pt.x, pt.v,
                                *pt.c, self.flags, self.offender, self.speed],
                        block_dim=reduce.BLOCK, device=self.device)  # fmt: skip

    def _correct_density(self):
        """Spread packed particles apart (see density.py): a second solve with this step's
        matrix, in narrow-band mode closed at the band's floor and keeping the volume."""
        pt = self.flip_particles
        if pt.count == 0:
            return
        dc = self.density_correction
        dc.splat(pt)
        phi, unknowns, anchor, deepest = self.levelset.phi, self.active, None, NO_FLOOR
        if self.band is not None:
            band = self.band
            unknowns = dc.close_at_floor(phi, band.deep, self.active)
            self._launch(build_system, self.shape, [self.grid, phi, unknowns, *self.weights, self.diag, self.cx,
                                                    self.cy, self.cz])  # fmt: skip
            if self.mg is not None:
                self.mg.set_matrix(self.diag, self.cx, self.cy, self.cz)
            # the band's particle count is not the water's volume (the band gains and loses
            # particles), so the correction keeps the volume itself
            deepest, anchor = 0.5 * band.deep, band.anchor
            band.measure_volume(phi, self.nodes, unknowns, deepest, self.rhs)
        dc.right_hand_side(phi, unknowns, self.weights, deepest, anchor, self.rhs)
        self._solve(dc.q, DENSITY_TOLERANCE)
        for c in self._components():
            self._scratch[c].zero_()
        self._subtract_gradient(dc.q, self._scratch, self._valid_scratch, unknowns)
        for c in self._components():
            dc.limit(self._scratch[c])
        self._launch(displace_particles, pt.count, [self.grid, *self._scratch, self.nodes, self.box_lo, self.box_hi,
                                                    pt.x])  # fmt: skip

    def _measure_speed(self):
        fastest = self.speed[0:1]
        fastest.zero_()
        if self.flip_particles.count:
            reduce.max_norm(self.flip_particles.v[: self.flip_particles.count], fastest)

    # ---- the interface used by gridwaves.simulation -------------------------------------

    def _keep_u_old(self):
        # the FLIP increment u_new - u_old must compare like with like near the surface,
        # so u_old is the particle velocity extrapolated as u_new will be
        for c in self._components():
            if self._forces_in_transfer():
                # P2G wrote vel_old and valid; the faces without mass take the extrapolation
                extrapolate(self.grid, c, self.vel_old[c], self.valid[c], self._scratch[c], self._valid_scratch[c],
                            EXTRAPOLATION_LAYERS, self.tiles)  # fmt: skip
                self._launch(keep_extrapolated, self.mass[c].shape, [self.mass[c], self.vel_old[c], self.vel[c]])
                continue
            self._launch(valid_where_mass, self.mass[c].shape, [self.mass[c], self.valid[c]])
            extrapolate(self.grid, c, self.vel[c], self.valid[c], self._scratch[c], self._valid_scratch[c],
                        EXTRAPOLATION_LAYERS, self.tiles)  # fmt: skip
            wp.copy(self.vel_old[c], self.vel[c])

    def _before_pressure(self):
        """Transfers, forces, level set and the pressure system: fixed work on fixed arrays."""
        with self._phase("level_set"):
            # from the last step's level set, which a checkpoint carries: a resumed run
            # flags the same tiles
            self.levelset.flag_tiles()
        with self._phase("transfer"):
            self._particles_to_faces(with_forces=self._forces_in_transfer())
        with self._phase("extrapolate"):
            self._keep_u_old()
        if not self._forces_in_transfer():
            with self._phase("forces"):
                self._add_body_forces()
        with self._phase("level_set"):
            merge = self._merge_deep_level_set if self.band is not None else None
            self.levelset.build(self.flip_particles, self.radius, self.per_cell, merge)
        with self._phase("pressure"):
            self._build_pressure_system()

    def _after_pressure(self):
        with self._phase("pressure"):
            self._subtract_pressure_gradient()
            self._launch(accumulate_pressure, self.shape, [self.active, self.q, self.rho, self.pressure_sum])
        with self._phase("extrapolate"):
            self._extrapolate_and_constrain()

    def _run_recorded(self, name, body):
        """Run ``body`` as a graph recorded on first use (every launch in it has fixed arrays
        and reads time and dt from ``clock``), or directly while the phases are timed.
        A graph is recorded again when the particle arrays or the waves were replaced."""
        if self.timing:
            body()
            return
        key = (name, self.flip_particles.generation, self._waves_generation)
        graph = self._graphs.get(key)
        if graph is None:
            # recording runs nothing (the body must not run twice: it subtracts a gradient);
            # ScopedCapture loads the modules it needs first
            with wp.ScopedCapture(device=self.device) as capture:
                body()
            self._graphs = {k: v for k, v in self._graphs.items() if k[0] != name}
            graph = self._graphs[key] = capture.graph
        wp.capture_launch(graph)

    def step(self, dt):
        """Advance by dt (s)."""
        self._step_seconds = {}  # a phase may run in several pieces; each step sums them
        if self.step_index % GROWTH_EVERY == 0 and self.top < self.box_shape[2]:
            top = grown_top(self.case, float(self.speed.numpy()[1]), self.top)
            if top != self.top:
                self.grow(top)
        with wp.ScopedDevice(self.device):
            if self.band is not None:
                with self._phase("narrow_band"):
                    self._advance_deep_water()
            else:
                with self._phase("sort"):
                    self.flip_particles.sort_by_cell()
            self.clock.assign(clock_values(dt, self.time))
            self._run_recorded("before", self._before_pressure)
            with self._phase("pressure"):
                self._solve_pressure()
            self._run_recorded("after", self._after_pressure)
            with self._phase("advect"):
                self._advance_particles(dt)
            if self.step_index % DENSITY_EVERY == 0:
                with self._phase("density"):
                    self._correct_density()
        for name, seconds in self._step_seconds.items():
            self.phase_seconds[name].append(seconds)
        self.time += dt
        self.last_dt = dt
        self._pressure_elapsed += dt
        self.step_index += 1
        return {"iterations": self.last_iterations, "residual": self.last_residual}

    # ---- checkpoints -------------------------------------------------------------

    def state(self):
        """Everything the next step reads, as host arrays (``state.CARRIED``): restoring it
        on the CPU replays the same steps bit for bit (the narrow band's random seeding is
        keyed on the step)."""
        return carried_state.save(self)

    def restore(self, state):
        """Put back a ``state()`` (in arrays of its height, ``extent.py``)."""
        top = carried_state.stored_top(state)
        if top != self.top:
            with wp.ScopedDevice(self.device):
                self._allocate(top)
        carried_state.load(self, state)

    def set_waves(self, waves):
        """Use ``waves`` (resolved Wave objects) from the next step on."""
        self.waves = tuple(waves)
        self.wave_table = upload_waves(self.waves, self.device)
        self._waves_generation += 1
        self.peak_wave_acceleration = peak_wave_acceleration(self.waves)

    def stable_dt(self):
        u_max = float(self.speed.numpy()[0])
        a_max = self.gravity + self.peak_wave_acceleration
        return self.cfl * self.dx / (u_max + math.sqrt(self.dx * a_max))

    def health(self):
        flags = self.flags.numpy()
        if not flags.any():
            if not math.isfinite(self.last_residual) or self.last_residual > 1e3:
                return Problem(f"the pressure solve diverged (relative residual {self.last_residual:.3g})")
            # the step was chosen from the speed before it; a flow that outran it by far
            # has broken the CFL condition the transfers rely on
            cells = float(self.speed.numpy()[0]) * self.last_dt / self.dx
            if cells > max(2.0, 2.0 * self.cfl):
                return Problem(f"CFL condition broken: particles now move {cells:.1f} cells per step "
                               f"(time.cfl = {self.cfl})")  # fmt: skip
            return None
        who = self.offender.numpy()
        x = self.flip_particles.x.numpy()
        for code, cause in ((NONFINITE, "NaN/Inf in a particle's position or velocity"),
                            (TOO_FAST, f"particle speed above output.max_speed = {self.max_speed_bound} m/s"),
                            (LEFT_DOMAIN, "a particle jumped more than two cells out of the domain")):  # fmt: skip
            if flags[code]:
                where = tuple(float(c) for c in x[who[code]])
                if not all(map(math.isfinite, where)):
                    where = None
                return Problem(f"{cause} ({int(flags[code])} particle(s))", where)
        return None

    def indicator(self):
        return self.levelset.phi

    def indicator_columns(self, xy, on_device=False):
        if self._columns is None or self._columns.shape[0] != len(xy):
            self._columns = wp.zeros((len(xy), self.grid.nz), dtype=float, device=self.device)
            self._column_xy = wp.array(np.asarray(xy, dtype=np.float32), dtype=wp.vec2, device=self.device)
        wp.launch(sample_columns, dim=self._columns.shape, inputs=[self.grid, self.levelset.phi, self._column_xy,
                                                                    self._columns], device=self.device)  # fmt: skip
        return self._columns if on_device else self._columns.numpy().copy()  # the buffer is reused next step

    def _cell_arrays(self):
        """Scratch cell arrays for output (allocated on first use) and the solid cells."""
        if self._out is None:
            self._out = [wp.zeros(self.shape, dtype=float, device=self.device) for _ in range(3)]
        return self._out, self.solid

    def velocity(self, on_device=False):
        out, solid = self._cell_arrays()
        self._launch(water_velocity, self.shape, [self.grid, *self.vel, self.levelset.phi, solid, *out])
        if on_device:
            return tuple(out)
        # the buffers are reused: on the CPU numpy() is a view of them, on a GPU already a copy
        return tuple(a.numpy().copy() if a.device.is_cpu else a.numpy() for a in out)

    def obstacle_loads(self, on_device=False):
        """(bodies, 2, 3): the force (N) and moment (N m) of the water on each body in the last
        step (``gridwaves.loads``)."""
        if self.body_loads is None:  # its cells are found once, on first use
            self.body_loads = BodyLoads(self.case, self.grid, self.device)
        return self.body_loads.measure(self.active, self.q, self.rho / max(self.last_dt, 1e-30), on_device)

    def face_velocity(self):
        """(u, v, w) on the faces normal to x, y, z, as the step left them (m/s): (nx + 1, ny, nz),
        (nx, ny + 1, nz), (nx, ny, nz + 1); extrapolated a few cells into the air."""
        return tuple(a.numpy().copy() for a in self.vel)

    def pressure(self, on_device=False):
        """Pressure at the cell centres (Pa), the mean over the steps since ``start_frame()``
        (before the frame's first step, the last step's): NaN outside the water."""
        if self._mean_pressure is None:
            self._mean_pressure = wp.zeros(self.shape, dtype=float, device=self.device)
        if self._pressure_elapsed > 0.0:
            source, factor, divisor = self.pressure_sum, 1.0, self._pressure_elapsed
        else:
            source, factor, divisor = self.q, self.rho, max(self.last_dt, 1e-30)
        self._launch(water_pressure, self.shape, [self.active, source, float(factor), float(divisor),
                                                  self._mean_pressure])  # fmt: skip
        return self._mean_pressure if on_device else self._mean_pressure.numpy().copy()  # the buffer is reused

    def start_frame(self):
        """Begin the next frame's mean pressure."""
        self.pressure_sum.zero_()
        self._pressure_elapsed = 0.0

    def particles(self):
        pt = self.flip_particles
        n = pt.count
        return {"position": pt.x.numpy()[:n], "velocity": pt.v.numpy()[:n], "id": pt.ident.numpy()[:n].copy()}

    def diagnostics(self):
        (fraction, speed2, _), solid = self._cell_arrays()
        t = self.tiles
        fraction.zero_()  # outside the wet tiles: air, no water and no kinetic energy
        speed2.zero_()
        self._launch(water_integrands, t.cells(), [self.grid, t.tiling, t.wet_list, t.wet_count, *self.vel,
                                                  self.levelset.phi, solid, fraction, speed2])  # fmt: skip
        sums = wp.zeros(2, dtype=wp.float64, device=self.device)
        reduce.total(fraction.flatten(), sums[0:1])
        reduce.total(speed2.flatten(), sums[1:2])
        volume, ke = sums.numpy()
        cell = self.dx**self.dim
        return {
            "water_volume": float(volume) * cell,
            "kinetic_energy": 0.5 * self.rho * float(ke) * cell,
            "max_speed": float(self.speed.numpy()[0]),
            "particle_count": self.flip_particles.count,
            "density_error": math.nan,
        }
