"""The figures of ``gridwaves compare``: eta(x, t) side by side, crest paths, gauges, fronts.

Each function draws one PNG from already aligned data. They use ``matplotlib.figure``
directly (no pyplot), so they run headless and leave no global state behind.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure

from ..output import names as N


def _centre_line(eta):
    """eta (time, x) along the middle of the tank (2D: the only y)."""
    return eta.isel({N.Y: eta.sizes[N.Y] // 2})


def eta_xt(eta_a, eta_b, labels, crests, out):
    """eta(x, t) of both files and their difference, with the tracked crests on top.

    Args:
        eta_a, eta_b: eta (time, y, x) at common times (s) on one grid.
        labels: (label of a, label of b).
        crests: list of (x of crest in a, x of crest in b, name) arrays along time.
        out: PNG path.
    """
    a, b = _centre_line(eta_a), _centre_line(eta_b)
    t = a[N.TIME].values
    x = a[N.X].values
    diff = (b - a).values
    lim = np.nanmax(np.abs(np.concatenate([a.values.ravel(), b.values.ravel()]))) or 1.0
    dlim = np.nanmax(np.abs(diff)) if np.isfinite(diff).any() else 0.0
    dlim = dlim or 1e-6
    fig = Figure(figsize=(15, 5), layout="constrained")
    axes = fig.subplots(1, 3, sharex=True, sharey=True)
    for ax, field, title in ((axes[0], a.values, labels[0]), (axes[1], b.values, labels[1])):
        im = ax.pcolormesh(x, t, field, cmap="RdBu_r", vmin=-lim, vmax=lim, shading="nearest")
        ax.set_title(title)
        for k, (xa, xb, name) in enumerate(crests):
            ax.plot(xa if ax is axes[0] else xb, t, color="k", lw=1, ls="-" if k == 0 else "--", label=f"{name} crest")
    fig.colorbar(im, ax=axes[:2], label="eta (m)", shrink=0.9)
    im = axes[2].pcolormesh(x, t, diff, cmap="PuOr_r", vmin=-dlim, vmax=dlim, shading="nearest")
    axes[2].set_title("difference (b - a)")
    fig.colorbar(im, ax=axes[2], label="eta difference (m)", shrink=0.9)
    for ax in axes:
        ax.set_xlabel("x (m)")
    axes[0].set_ylabel("t (s)")
    if crests:
        axes[0].legend(loc="upper left", fontsize="small")
    fig.savefig(out, dpi=110)


def crest_paths(times, waves, labels, out):
    """Crest position and height of each wave against time, both files.

    Args:
        times: common times (s).
        waves: list of dicts with name, position_a, position_b, height_a, height_b (arrays along times).
        labels: (label of a, label of b).
        out: PNG path.
    """
    fig = Figure(figsize=(10, 7), layout="constrained")
    pos, hgt = fig.subplots(2, 1, sharex=True)
    for k, w in enumerate(waves):
        colour = f"C{k}"
        for key, style, label in (("a", "-", labels[0]), ("b", "--", labels[1])):
            pos.plot(times, w[f"position_{key}"], style, color=colour, label=f"{w['name']}: {label}")
            hgt.plot(times, w[f"height_{key}"], style, color=colour)
    pos.set_ylabel("crest position along travel (m)")
    hgt.set_ylabel("crest height (m)")
    hgt.set_xlabel("t (s)")
    pos.legend(fontsize="small")
    fig.savefig(out, dpi=110)


def series_pairs(panels, labels, ylabel, out):
    """One panel per series pair (gauges, fronts): a, b and b - a against time.

    Args:
        panels: list of (title, times (s), values a, values b).
        labels: (label of a, label of b).
        ylabel: the quantity and its unit.
        out: PNG path.
    """
    fig = Figure(figsize=(10, 2.6 * len(panels) + 0.6), layout="constrained")
    axes = np.atleast_1d(fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0])
    for ax, (title, t, va, vb) in zip(axes, panels):
        ax.plot(t, va, label=labels[0])
        ax.plot(t, vb, "--", label=labels[1])
        ax.plot(t, vb - va, color="0.5", lw=0.8, label="b - a")
        ax.set_title(title, fontsize="medium")
        ax.set_ylabel(ylabel)
    axes[0].legend(fontsize="small")
    axes[-1].set_xlabel("t (s)")
    fig.savefig(out, dpi=110)
