"""Previews while a case runs: PNG views every few frames and an animation at the end.

Each preview is an orthographic picture of the water coloured by its speed, like the
seed paper's figure 1: a side view (looking along +y, as through the glass wall at
y = 0) and, in 3D, a top view (looking down). A pixel shows the first cell the line
of sight meets that holds water or a solid: water in the colour of its speed |u|,
solids (bed and blocks) grey, nothing (air, or the bare tank floor from above)
pale. The still-water level is a dashed line in the side view; the top view is
shaded by the slope of the free surface so that crests read as ridges.

The views are built from the simulation's state at each frame (velocity at cell
centres, NaN in air and solids, and eta), as a callback of ``gridwaves.Simulation``. The animation plays the previews at real-time speed: an
MP4 (matplotlib's FFMpegWriter) where ffmpeg is installed, else a GIF (Pillow).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..geometry import solid_distance

AIR, WATER, SOLID = 0, 1, 2
SOLID_RGB = (0.55, 0.55, 0.55)
EMPTY_RGB = {"side": (1.0, 1.0, 1.0), "top": (0.93, 0.90, 0.82)}  # air; the tank floor seen from above
COLOURMAP = "viridis"
MAX_PREVIEWS = 40  # the default spacing keeps a run to about this many previews
# light from the upper left (unit vector in x, y), for the slope shading of the top view
LIGHT = np.array([-1.0, 1.0]) / math.sqrt(2.0)


def solid_cells(case):
    """(nx, ny, nz) booleans: cell centres inside the bed or a block."""
    dom = case.spec.domain
    nx, ny, nz = dom.shape
    h = dom.cell_size
    xs = (np.arange(nx) + 0.5) * h
    ys = (np.arange(ny) + 0.5) * h if dom.dimensions == 3 else np.zeros(1)
    zs = (np.arange(nz) + 0.5) * h
    X, Y, Z = np.meshgrid(xs, ys, zs, indexing="ij")
    return solid_distance(case, X, Y, Z) < 0


def speed_scale(case):
    """Top of the colour scale (m/s): the fastest wave's celerity, or the shallow-water speed without waves.

    A breaking crest moves at about the celerity of its wave, so the scale is fixed
    for the whole run and frames can be compared.
    """
    speeds = [abs(w.speed) for w in case.spec.wave]
    if speeds and max(speeds) > 0:
        return max(speeds)
    return math.sqrt(case.spec.domain.gravity * max(case.spec.water.level, case.spec.domain.cell_size))


def first_hit(wet, solid, axis, reverse=False):
    """What a line of sight along ``axis`` meets first: kind (AIR/WATER/SOLID) and cell index.

    Args:
        wet, solid: (nx, ny, nz) booleans.
        axis: the axis looked along (1 for the side view, 2 for the top view).
        reverse: look from the high end of the axis (from above for axis 2).

    Returns:
        (kind, index): integer arrays over the other two axes; index is -1 where the
        line meets nothing.
    """
    filled = wet | solid
    if reverse:
        filled, wet = np.flip(filled, axis), np.flip(wet, axis)
    seen = filled.any(axis=axis)
    k = np.argmax(filled, axis=axis)
    hit_wet = np.take_along_axis(wet, np.expand_dims(k, axis), axis).squeeze(axis)
    kind = np.where(~seen, AIR, np.where(hit_wet, WATER, SOLID))
    if reverse:
        k = filled.shape[axis] - 1 - k
    return kind, np.where(seen, k, -1)


def view(speed, wet, solid, axis, reverse=False):
    """One orthographic view: (kind, speed) over the two axes other than ``axis``; speed NaN off water."""
    kind, k = first_hit(wet, solid, axis, reverse)
    s = np.take_along_axis(speed, np.expand_dims(np.maximum(k, 0), axis), axis).squeeze(axis)
    return kind, np.where(kind == WATER, s, np.nan)


def colour_image(kind, speed, vmax, empty, shade=None):
    """RGB image (rows along the second axis, bottom first) of a view."""
    import matplotlib

    cmap = matplotlib.colormaps[COLOURMAP]
    rgb = np.empty(kind.shape + (3,))
    rgb[:] = empty
    rgb[kind == SOLID] = SOLID_RGB
    water = kind == WATER
    rgb[water] = cmap(np.clip(speed[water] / vmax, 0.0, 1.0))[:, :3]
    if shade is not None:
        rgb[water] *= shade[water, None]
    return np.clip(rgb, 0.0, 1.0).transpose(1, 0, 2)


def slope_shade(eta, cell):
    """Brightness factor in [0.6, 1.2] from the slope of eta (nx, ny): lit facing the light, dark facing away."""
    gx, gy = np.gradient(np.nan_to_num(eta, nan=0.0), cell)
    # the normal of z = eta(x, y) is (-gx, -gy, 1); project it on the light direction
    lit = -(gx * LIGHT[0] + gy * LIGHT[1]) / np.sqrt(1.0 + gx**2 + gy**2)
    return np.clip(1.0 + 1.5 * lit, 0.6, 1.2)


class Previews:
    """The callback (every frame) that draws previews and collects the animation.

    Args:
        case: the ``Case`` being run.
        folder: where the PNGs go (created), e.g. ``<out stem>_preview``.
        animation: the animation file without suffix; ``.gif``, or ``.mp4`` with ffmpeg.
        every: draw every ``every``-th frame (frame 0 included); default so that a run
            gives about ``MAX_PREVIEWS`` previews.
        dpi: resolution of the PNGs and the animation.
    """

    def __init__(self, case, folder, animation, every=None, dpi=90):
        import shutil

        spec = case.spec
        self.case = case
        self.folder = Path(folder)
        frames = int(round(spec.time.duration / spec.output.interval)) + 1
        self.every = every or max(1, math.ceil(frames / MAX_PREVIEWS))
        self.dpi = dpi
        self.vmax = speed_scale(case)
        self.solid = solid_cells(case)
        self.written = []
        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"cannot create the preview folder {self.folder}: {exc.strerror or exc}") from None
        # real time: one preview every `every` frames of `interval` seconds
        self.fps = min(30.0, max(1.0, 1.0 / (self.every * spec.output.interval)))
        self.animation = Path(animation).with_suffix(".mp4" if shutil.which("ffmpeg") else ".gif")
        self._movie = None  # matplotlib's FFMpegWriter, for an MP4
        self._gif_frames = []  # PIL images, for a GIF
        self._figure = None

    # ---- drawing -------------------------------------------------------------------

    def _build_figure(self):
        import matplotlib
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        dom = self.case.spec.domain
        three_d = dom.dimensions == 3
        width = 10.0
        side_h = max(1.2, width * dom.height / dom.length)
        top_h = max(1.2, width * dom.width / dom.length) if three_d else 0.0
        fig = Figure(figsize=(width + 1.4, side_h + top_h + 1.0), dpi=self.dpi, layout="constrained")
        FigureCanvasAgg(fig)
        heights = [side_h, top_h] if three_d else [side_h]
        axes = fig.subplots(len(heights), 1, sharex=True, squeeze=False, height_ratios=heights)[:, 0]
        blank = np.ones((2, 2, 3))
        side = axes[0].imshow(blank, origin="lower", extent=(0, dom.length, 0, dom.height), interpolation="nearest")
        axes[0].axhline(self.case.spec.water.level, color="0.3", lw=0.8, ls="--")
        axes[0].set_ylabel("z (m)")
        axes[0].set_aspect("equal")
        images = [side]
        if three_d:
            top = axes[1].imshow(blank, origin="lower", extent=(0, dom.length, 0, dom.width), interpolation="nearest")
            axes[1].set_ylabel("y (m)")
            axes[1].set_aspect("equal")
            images.append(top)
        axes[-1].set_xlabel("x (m)")
        mappable = matplotlib.cm.ScalarMappable(matplotlib.colors.Normalize(0.0, self.vmax), COLOURMAP)
        fig.colorbar(mappable, ax=list(axes), label="speed (m/s)", shrink=0.9)
        self._title = fig.suptitle(" ")
        # lay the figure out once: the constrained layout would otherwise be solved again
        # on every draw, which costs more than drawing
        fig.canvas.draw()
        fig.set_layout_engine("none")
        self._figure, self._images = fig, images
        if self.animation.suffix == ".mp4":
            import matplotlib.animation as manimation

            self._movie = manimation.FFMpegWriter(fps=self.fps)
            self._movie.setup(fig, str(self.animation), dpi=self.dpi)

    def images(self, sim):
        """The RGB images of the simulation's current state: the side view and, in 3D, the top view."""
        u, v, w = sim.velocity()
        speed = np.sqrt(u * u + v * v + w * w)
        wet = np.isfinite(speed)
        kind, s = view(speed, wet, self.solid, axis=1)
        out = [colour_image(kind, s, self.vmax, EMPTY_RGB["side"])]
        if self.case.spec.domain.dimensions == 3:
            kind, s = view(speed, wet, self.solid, axis=2, reverse=True)
            shade = slope_shade(sim.eta(), self.case.spec.domain.cell_size)
            out.append(colour_image(kind, s, self.vmax, EMPTY_RGB["top"], shade))
        return out

    def __call__(self, sim):
        from PIL import Image

        if sim.frame_index % self.every:
            return
        if self._figure is None:
            self._build_figure()
        for image, rgb in zip(self._images, self.images(sim)):
            image.set_data(rgb)
        self._title.set_text(f"{self.case.spec.title or self.case.name}   t = {sim.time:.3f} s")
        path = self.folder / f"frame_{sim.frame_index:04d}.png"
        canvas = self._figure.canvas
        canvas.draw()
        picture = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3])
        try:
            picture.save(path)
            if self._movie is not None:
                self._movie.grab_frame()
        except OSError as exc:
            raise UserError(f"cannot write preview {path}: {exc.strerror or exc}") from None
        if self._movie is None:
            self._gif_frames.append(picture)
        self.written.append(path)

    def close(self):
        """Write the animation of the previews drawn; returns its path, or None without previews."""
        if not self.written:
            return None
        try:
            if self._movie is not None:
                self._movie.finish()
            else:
                # what matplotlib's PillowWriter does, from the frames already drawn
                first, *rest = self._gif_frames
                first.save(self.animation, save_all=True, append_images=rest, duration=int(1000 / self.fps), loop=0)
        except OSError as exc:
            raise UserError(f"cannot write the animation {self.animation}: {exc.strerror or exc}") from None
        self._gif_frames = []
        return self.animation
