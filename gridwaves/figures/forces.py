"""``gridwaves forces``: the forcing of a case drawn before it is simulated.

Three panels like the seed paper's figures 3 and 4: the vertical force a_z over the
still water at time T (side view in 2D, top view at the still-water level in 3D)
with each crest and breaking point marked; a_z along the still surface at several
times up to T; and the horizontal force a_x against the vertical displacement dz.
"""

from __future__ import annotations

import math

import matplotlib.pyplot as plt
import numpy as np

from ..geometry import solid_distance
from ..waves import evaluate, load_waves


def _mark_waves(ax, waves, t, lateral=None):
    for w in waves:
        th = math.radians(w.direction)
        c, s = math.cos(th), math.sin(th)
        x0, y0 = w.origin
        crest = float(w.crest_position(t))
        for pos, style, label in ((crest, "--", "crest"), (w.x_break, "-", "break")):
            if abs(pos) > 1e20:
                continue
            colour = "k" if label == "crest" else "r"
            if lateral is None:
                ax.axvline(x0 + pos * c, ls=style, color=colour, lw=1, label=f"{w.name} {label}")
            else:
                # a line across the crest, perpendicular to the direction of travel
                px, py = x0 + pos * c, y0 + pos * s
                L = lateral
                ax.plot([px + L * s, px - L * s], [py - L * c, py + L * c], style, color=colour, lw=1,
                        label=f"{w.name} {label}")  # fmt: skip


def draw_forces(case, time, out_path, resolution=400):
    """Write the forcing figure of ``case`` at simulated ``time`` (s) to ``out_path`` (PNG)."""
    fig = forces_figure(case, time, load_waves(case), resolution)
    fig.savefig(out_path, dpi=110)
    plt.close(fig)


def forces_figure(case, time, waves, resolution=400):
    """The forcing figure of ``waves`` (resolved ``Wave`` objects) in the tank of ``case`` at ``time`` (s).

    Returns:
        The matplotlib Figure (the caller saves and closes it).
    """
    spec = case.spec
    dom = spec.domain
    level = spec.water.level
    fig, axes = plt.subplots(3, 1, figsize=(9, 10), constrained_layout=True)

    x = np.linspace(0.0, dom.length, resolution)
    if dom.dimensions == 2:
        z = np.linspace(0.0, dom.height, max(50, int(resolution * dom.height / dom.length)))
        X, Z = np.meshgrid(x, z, indexing="xy")
        _, _, az = evaluate(waves, X, 0.0, Z, Z, time)  # at rest: dz = 0, so a_x = 0
        solid = solid_distance(case, X, 0.0, Z) < 0
        az = np.where(Z < level, az, np.nan)
        im = axes[0].pcolormesh(X, Z, az, shading="auto", cmap="viridis")
        axes[0].contourf(X, Z, solid.astype(float), levels=[0.5, 1.5], colors=["0.5"])
        axes[0].set_ylabel("z (m)")
        axes[0].set_title(f"vertical wave force a_z over the still water at t = {time:g} s (side view)")
        _mark_waves(axes[0], waves, time)
    else:
        y = np.linspace(0.0, dom.width, max(50, int(resolution * dom.width / dom.length)))
        X, Y = np.meshgrid(x, y, indexing="xy")
        zs = np.full_like(X, level * 0.999)
        _, _, az = evaluate(waves, X, Y, zs, zs, time)
        solid = solid_distance(case, X, Y, zs) < 0
        im = axes[0].pcolormesh(X, Y, np.where(solid, np.nan, az), shading="auto", cmap="viridis")
        axes[0].set_ylabel("y (m)")
        axes[0].set_aspect("equal")
        axes[0].set_title(f"vertical wave force a_z at the still-water level, t = {time:g} s (top view)")
        _mark_waves(axes[0], waves, time, lateral=dom.width)
        axes[0].set_ylim(0, dom.width)
    fig.colorbar(im, ax=axes[0], label="a_z (m s-2)")
    axes[0].set_xlim(0, dom.length)
    axes[0].set_xlabel("x (m)")
    if waves:
        axes[0].legend(loc="upper right", fontsize=7)

    # a_z along the still surface, along each wave's own direction of travel
    for w in waves:
        th = math.radians(w.direction)
        s_axis = np.linspace(-dom.length, 2 * dom.length, 3 * resolution)
        px = w.origin[0] + s_axis * math.cos(th)
        py = w.origin[1] + s_axis * math.sin(th)
        keep = (px >= 0) & (px <= dom.length) & (py >= 0) & (py <= max(dom.width, 0.0) + 1e-12)
        if dom.dimensions == 2:
            keep = (px >= 0) & (px <= dom.length)
            py = np.zeros_like(px)
        zsurf = np.full_like(px, level)
        for tt in np.linspace(max(w.start_time, 0.0), max(time, w.start_time), 4):
            _, _, a = evaluate([w], px, py, zsurf, zsurf, tt)
            axes[1].plot(s_axis[keep], a[keep], label=f"{w.name}, t = {tt:.2f} s")
        if abs(w.x_break) < 1e20:
            axes[1].axvline(w.x_break, color="r", lw=1)
    axes[1].set_xlabel("distance along the direction of travel x' (m)")
    axes[1].set_ylabel("a_z (m s-2)")
    axes[1].set_title("vertical force along the still surface (red: breaking point; zero beyond it)")
    if waves:
        axes[1].legend(fontsize=7, ncol=2)

    dz = np.linspace(-level if level > 0 else -0.5, level if level > 0 else 0.5, 400)
    for w in waves:
        th = math.radians(w.direction)
        crest = float(w.crest_position(max(time, w.start_time)))
        px, py = w.origin[0] + crest * math.cos(th), w.origin[1] + crest * math.sin(th)
        ax_, ay_, _ = evaluate([w], px, py, level + dz, level, max(time, w.start_time))
        along = ax_ * math.cos(th) + ay_ * math.sin(th)
        axes[2].plot(dz, along, label=f"{w.name}: H = {w.height} m")
        axes[2].axvline(math.asinh(1.0) / w.shape_factor, color="0.6", lw=0.8, ls=":")
    axes[2].set_xlabel("vertical displacement from rest dz = z - z0 (m)")
    axes[2].set_ylabel("a_x along the direction of travel (m s-2)")
    axes[2].set_title("horizontal force against displacement (dotted: peak at A dz = asinh(1))")
    axes[2].axhline(0, color="k", lw=0.5)
    if waves:
        axes[2].legend(fontsize=7)
    fig.suptitle(spec.title or case.name)
    return fig
