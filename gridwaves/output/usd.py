"""One animated USD stage per run, for Blender, Houdini, Omniverse or any USD renderer.

``gridwaves run --export usd`` writes ``<out stem>.usdc``: one time sample per output
frame (time code = frame number, ``framesPerSecond`` = 1 / output.interval, so a
viewer plays it in simulated time), z up, metres (``metersPerUnit`` = 1):

- ``/root/surface``: the water's closed surface of each frame (the marching-cubes
  mesh of ``gridwaves.output.meshes``, extruded across y in 2D), with per-vertex
  ``velocities`` (m/s, that of the nearest water cell) for motion blur, and
  ``displayColor`` (the speed in the previews' colour scale, linear 0-1 floats);
- ``/root/particles``: the solver's particles as ``UsdGeom.Points`` with
  ``velocities``, ``widths`` (the particle spacing) and persistent ``ids`` (a particle
  keeps its id from frame to frame; a grid particle the narrow band creates takes a
  new one, and the id of one it removes is not used again);
- ``/root/block_N``: the blocks, as cubes; ``/root/bed``: the bed profile as a height
  field; ``/root/obstacle_N`` (and ``/root/bathymetry_N``, a 3D bed grid): the mesh solids.

The stage is built with Warp's ``warp.render.UsdRenderer`` (stage, lights, up axis,
meshes, points and cubes); velocities and ids, which it does not write, are set on
its prims through ``pxr`` directly. The file is saved after every frame, so a run
stopped early leaves a stage of the frames so far.
"""

from __future__ import annotations

import numpy as np

from ..errors import NotAvailable, UserError
from ..obstacles import mesh_solids
from .meshes import EXTRUDED_CELLS, nearest_wet_cells, surface_mesh


def _pxr():
    try:
        from pxr import UsdGeom, Vt
    except ImportError:
        raise NotAvailable("--export usd needs Pixar's USD: pip install usd-core") from None
    return UsdGeom, Vt


def bed_surface(case):
    """The bed as a triangulated height field across the tank (the slab's width in 2D).

    Returns:
        (vertices, triangles): (n, 3) float32 positions in m and (m, 3) int32 indices,
        wound so that normals point up, out of the bed.
    """
    dom = case.spec.domain
    profile = np.array(case.spec.bed.profile, dtype=float)
    inside = profile[(profile[:, 0] > 0.0) & (profile[:, 0] < dom.length), 0]
    xs = np.unique(np.concatenate([np.linspace(0.0, dom.length, dom.shape[0] + 1), inside]))
    width = dom.width if dom.dimensions == 3 else EXTRUDED_CELLS * dom.cell_size
    zs = case.spec.bed.elevation(xs)
    n = len(xs)
    verts = np.concatenate([np.column_stack([xs, np.full(n, y), zs]) for y in (0.0, width)]).astype(np.float32)
    i = np.arange(n - 1)
    # quad (i, i+1) on the y = 0 row and (n+i, n+i+1) on the far row, counter-clockwise from above
    tris = np.concatenate([np.column_stack([i, i + 1, n + i + 1]), np.column_stack([i, n + i + 1, n + i])])
    return verts, tris.astype(np.int32)


def surface_velocity(vertices, velocity, cell, dimensions):
    """Velocity (n, 3) in m/s at mesh vertices: that of the nearest water cell (zero without water).

    Args:
        vertices: (n, 3) positions (m); a 2D case's extruded y is ignored.
        velocity: (u, v, w) at cell centres, (nx, ny, nz) each, NaN off water.
        cell: cell size (m).
        dimensions: 2 or 3.
    """
    u, v, w = velocity
    wet = np.isfinite(u) & np.isfinite(v) & np.isfinite(w)
    if not wet.any() or len(vertices) == 0:
        return np.zeros((len(vertices), 3), dtype=np.float32)
    flat = np.array(vertices, dtype=float)
    if dimensions == 2:
        flat[:, 1] = 0.0  # every slab vertex samples the one slice
    ijk = nearest_wet_cells(flat, wet, cell)
    return np.stack([u[ijk], v[ijk], w[ijk]], axis=1).astype(np.float32)


def linear_speed_colours(speed, vmax):
    """(n, 3) float32 colours of speeds in the previews' colour scale, linear (USD's displayColor
    is linear; the PLY files' 8-bit colours are sRGB)."""
    from .meshes import speed_colours

    srgb = speed_colours(speed, vmax).astype(np.float32) / np.float32(255.0)
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4).astype(np.float32)


def particle_spacing(case, backend):
    """Distance between neighbouring particles at rest (m): the points' width."""
    dom = case.spec.domain
    if backend == "sph":
        return case.spec.sph.spacing or dom.cell_size / 2
    per_cell = case.spec.grid.particles_per_cell or 2**dom.dimensions
    return dom.cell_size / round(per_cell ** (1.0 / dom.dimensions))


class UsdExport:
    """Callback (every frame) adding every frame to one animated USD stage.

    Args:
        case: the ``Case`` being run.
        path: the stage file (``.usdc`` binary, ``.usda`` text or ``.usd``).
        backend: "grid" or "sph" (the particles' spacing).
        particles: also write the particles (they dominate the file's size).
        append: add to an existing stage (a resumed run) instead of starting a new one; a
            frame written again replaces its time sample.
    """

    def __init__(self, case, path, backend, particles=True, append=False):
        from pxr import Usd
        from warp.render import UsdRenderer

        from .previews import solid_cells, speed_scale

        UsdGeom, _ = _pxr()
        self.case = case
        self.path = str(path)
        self.particles = particles
        self.solid = solid_cells(case)
        self.vmax = speed_scale(case)
        self.radius = 0.5 * particle_spacing(case, backend)
        from pathlib import Path

        try:
            stage = self.path
            if append and Path(self.path).is_file():
                stage = Usd.Stage.Open(self.path)
                for light in ("/dome_light", "/distant_light"):  # the renderer defines them again
                    stage.RemovePrim(light)
            self.renderer = UsdRenderer(stage, up_axis="Z", fps=1.0 / case.spec.output.interval)
        except Exception as exc:  # pxr's Tf errors: an unwritable folder, a taken name
            raise UserError(f"--export usd: cannot create {self.path}: {exc}") from None
        self.stage = self.renderer.stage
        if not isinstance(stage, str):  # the renderer starts the clock afresh: keep the frames already there
            self.stage.SetEndTimeCode(max(self.stage.GetRootLayer().ListAllTimeSamples() or [0.0]))
        UsdGeom.SetStageMetersPerUnit(self.stage, 1.0)
        self._solids()
        self.stage.Save()

    def _solids(self):
        r = self.renderer
        r.begin_frame(0.0)
        verts, tris = bed_surface(self.case)
        r.render_mesh("bed", verts, tris, colors=(0.55, 0.5, 0.4))
        dom = self.case.spec.domain
        for n, box in enumerate(self.case.spec.block):
            lo, hi = np.array(box.min, dtype=float), np.array(box.max, dtype=float)
            if dom.dimensions == 2:  # the slab's width across y
                lo, hi = np.insert(lo, 1, 0.0), np.insert(hi, 1, EXTRUDED_CELLS * dom.cell_size)
            r.render_box(f"block_{n}", tuple(0.5 * (lo + hi)), (0.0, 0.0, 0.0, 1.0), tuple(0.5 * (hi - lo)),
                         color=(0.6, 0.6, 0.6))  # fmt: skip
        for n, solid in enumerate(mesh_solids(self.case)):
            verts, tris = solid.triangles()
            r.render_mesh(f"{solid.kind}_{n}", verts, tris, colors=(0.6, 0.6, 0.6))

    def __call__(self, sim):
        UsdGeom, Vt = _pxr()
        dom = self.case.spec.domain
        r = self.renderer
        r.begin_frame(sim.time)
        verts, tris = surface_mesh(sim.indicator(on_device=True), self.solid, dom.cell_size, dom.dimensions,
                                   sim.device)  # fmt: skip
        vel = surface_velocity(verts, sim.velocity(), dom.cell_size, dom.dimensions)
        colours = linear_speed_colours(np.linalg.norm(vel, axis=1), self.vmax)
        mesh = UsdGeom.Mesh(self.stage.GetPrimAtPath(r.render_mesh("surface", verts, tris, colors=colours,
                                                                    update_topology=True)))  # fmt: skip
        mesh.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(vel), r.time)
        if self.particles:
            p = sim.particles()
            pos = np.asarray(p["position"], dtype=np.float32).reshape(-1, 3)
            pvel = np.asarray(p["velocity"], dtype=np.float32).reshape(-1, 3)
            rgb = linear_speed_colours(np.linalg.norm(pvel, axis=1), self.vmax)
            points = UsdGeom.Points(self.stage.GetPrimAtPath(r.render_points("particles", pos, self.radius, rgb,
                                                                              as_spheres=False)))  # fmt: skip
            points.GetVelocitiesAttr().Set(Vt.Vec3fArray.FromNumpy(pvel), r.time)
            points.GetIdsAttr().Set(Vt.Int64Array.FromNumpy(np.asarray(p["id"], dtype=np.int64)), r.time)
        r.end_frame()
        self.stage.Save()  # every frame: a run stopped early keeps the frames so far
