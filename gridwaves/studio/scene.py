"""The studio's 3D scene: the tank, the bed, the blocks and the water of the latest frame.

2D cases show the side view of the previews (``gridwaves.output.previews``) as an image
standing in the x-z plane, with the free surface drawn over it; 3D cases show the free
surface as a shaded mesh (``gridwaves.output.meshes.surface_mesh``) coloured by the top
view of the previews. Both use the previews' speed scale, fixed for the run.
"""

from __future__ import annotations

import math

import numpy as np

from ..output.meshes import speed_colours, surface_mesh
from ..output.previews import EMPTY_RGB, colour_image, solid_cells, speed_scale, view

OUTLINE_RGB = (40, 40, 40)
BED_RGB = (150, 140, 120)
BLOCK_RGB = (140, 140, 140)
SURFACE_RGB = (20, 60, 160)
MAX_PARTICLES = 200_000  # drawn at most; more are thinned evenly
# the side view's image stands in the x-z plane facing -y: a quarter turn about +x
SIDE_ON = (math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0)


def _box_edges(lo, hi):
    """The 12 edges of an axis-aligned box as (12, 2, 3) segment end points."""
    corners = np.array([[hi[a] if (k >> a) & 1 else lo[a] for a in range(3)] for k in range(8)])
    pairs = [(k, k | (1 << a)) for k in range(8) for a in range(3) if not (k >> a) & 1]
    return np.stack([corners[[i, j]] for i, j in pairs])


def _extent(case):
    """(length, width, height) of the tank in m; a 2D tank is drawn one cell wide."""
    dom = case.spec.domain
    return dom.length, dom.width if dom.dimensions == 3 else dom.cell_size, dom.height


def _box3(case, box):
    """An (x, z) or (x, y, z) box of the case as 3D corners."""
    if case.spec.domain.dimensions == 3:
        return np.array(box.min), np.array(box.max)
    _, width, _ = _extent(case)
    return np.array([box.min[0], 0.0, box.min[1]]), np.array([box.max[0], width, box.max[1]])


def _linear(rgb):
    """sRGB colours (uint8) as linear ones: glTF vertex colours are linear, and the page shows them as sRGB."""
    c = rgb / 255.0
    c = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return np.round(255.0 * c).astype(np.uint8)


class TankScene:
    """Draws a case into a viser scene.

    Args:
        scene: the server's ``SceneApi`` (seen by every connected browser).
        case: the ``Case``.
    """

    def __init__(self, scene, case):
        self.scene = scene
        self.case = case
        self.solid = solid_cells(case)
        self.vmax = speed_scale(case)
        self._particles = None  # the point cloud's handle while shown
        self._draw_tank()

    def _draw_tank(self):
        case, scene = self.case, self.scene
        length, width, height = _extent(case)
        scene.set_up_direction("+z")
        scene.add_line_segments("/tank/outline", _box_edges((0, 0, 0), (length, width, height)), OUTLINE_RGB,
                                thickness=2.0, thickness_units="screen")  # fmt: skip
        profile = np.array(case.spec.bed.profile, dtype=float)
        xs = np.concatenate([[0.0], np.clip(profile[:, 0], 0.0, length), [length]])
        zs = np.interp(xs, profile[:, 0], profile[:, 1]) if len(profile) > 1 else np.full(len(xs), profile[0, 1])
        if np.any(zs > 0):
            # the bed as a strip across the tank, from x = 0 to the length
            front, back = np.stack([xs, np.zeros_like(xs), zs], 1), np.stack([xs, np.full_like(xs, width), zs], 1)
            verts = np.concatenate([front, back])
            n = len(xs)
            faces = [[i, i + 1, n + i] for i in range(n - 1)] + [[i + 1, n + i + 1, n + i] for i in range(n - 1)]
            scene.add_mesh_simple("/tank/bed", verts, np.array(faces), color=BED_RGB, side="double")
        for i, box in enumerate(case.spec.block):
            lo, hi = _box3(case, box)
            scene.add_box(f"/tank/block{i}", color=BLOCK_RGB, dimensions=tuple(hi - lo), position=tuple((lo + hi) / 2))
        dom = case.spec.domain
        if dom.dimensions == 2:
            scene.add_image("/water/side", np.ones((dom.shape[2], dom.shape[0], 3), np.uint8) * 255, length, height,
                            format="png", position=(length / 2, -1e-3 * length, height / 2), wxyz=SIDE_ON)  # fmt: skip

    def camera(self):
        """(position, look_at) of a camera that shows the whole tank: side-on in 2D, from a corner in 3D."""
        length, width, height = _extent(self.case)
        centre = np.array([length / 2, width / 2, height / 2])
        span = max(length, width, height)
        # aimed right of the centre: the control panel covers the right of the page
        if self.case.spec.domain.dimensions == 2:
            centre[0] += 0.2 * length
            return tuple(centre + [0.0, -0.7 * span, 0.06 * span]), tuple(centre)
        centre[0] += 0.12 * length
        return tuple(centre + np.array([-0.45, -0.8, 0.55]) * span), tuple(centre)

    def draw(self, snapshot, show_particles):
        """Show the water of ``snapshot`` (a ``gridwaves.studio.session.Snapshot``)."""
        u, v, w = snapshot.velocity
        speed = np.sqrt(u * u + v * v + w * w)
        dom = self.case.spec.domain
        if dom.dimensions == 2:
            self._draw_side(speed, snapshot.eta)
        else:
            self._draw_surface(snapshot.indicator, speed)
        if show_particles and snapshot.particles is not None:
            self._particles = self._draw_particles(snapshot.particles)
        elif self._particles is not None:
            self._particles.remove()
            self._particles = None

    def _draw_side(self, speed, eta):
        dom = self.case.spec.domain
        kind, s = view(speed, np.isfinite(speed), self.solid, axis=1)
        rgb = colour_image(kind, s, self.vmax, EMPTY_RGB["side"])
        length, _, height = _extent(self.case)
        self.scene.add_image("/water/side", np.round(255 * rgb).astype(np.uint8), length, height, format="png",
                             position=(length / 2, -1e-3 * length, height / 2), wxyz=SIDE_ON)  # fmt: skip
        x = (np.arange(dom.shape[0]) + 0.5) * dom.cell_size
        z = self.case.spec.water.level + eta[:, 0]
        wet = np.isfinite(z)
        points = np.stack([x, np.full_like(x, -2e-3 * length), z], 1)
        segments = np.stack([points[:-1], points[1:]], 1)[wet[:-1] & wet[1:]]
        self.scene.add_line_segments("/water/surface", segments.astype(np.float32), SURFACE_RGB, thickness=2.0,
                                     thickness_units="screen")  # fmt: skip

    def _draw_surface(self, indicator, speed):
        import trimesh

        dom = self.case.spec.domain
        verts, tris = surface_mesh(indicator, self.solid, dom.cell_size, dom.dimensions, "cpu")
        if len(tris) == 0:
            return
        # each vertex takes the speed of the water seen from above in its column: the top
        # view of the previews, cheap enough to leave the solver's thread the interpreter
        _, top = view(speed, np.isfinite(speed), self.solid, axis=2, reverse=True)
        ij = np.clip(np.floor(verts[:, :2] / dom.cell_size).astype(int), 0, np.array(top.shape) - 1)
        rgb = _linear(speed_colours(top[ij[:, 0], ij[:, 1]], self.vmax))
        colours = np.concatenate([rgb, np.full((len(verts), 1), 255, np.uint8)], 1)
        mesh = trimesh.Trimesh(verts, tris, vertex_colors=colours, process=False)
        self.scene.add_mesh_trimesh("/water/surface", mesh)

    def _draw_particles(self, particles):
        pos = np.asarray(particles["position"], np.float32).reshape(-1, 3)
        vel = np.asarray(particles["velocity"], np.float32).reshape(-1, 3)
        keep = slice(None, None, max(1, math.ceil(len(pos) / MAX_PARTICLES)))
        pos, vel = pos[keep], vel[keep]
        if self.case.spec.domain.dimensions == 2:
            pos = pos.copy()
            pos[:, 1] = -3e-3 * self.case.spec.domain.length  # in front of the side view
        colours = speed_colours(np.linalg.norm(vel, axis=1), self.vmax)
        size = 0.5 * self.case.spec.domain.cell_size
        return self.scene.add_point_cloud("/water/particles", pos, colours, point_size=size, point_shape="circle")
