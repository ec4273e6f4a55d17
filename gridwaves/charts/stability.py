"""Stability maps of a sweep: ``gridwaves chart stability SWEEP_DIR``.

One map per backend over the sweep's one or two parameters (the axes with more than one
value, besides ``backend``), each cell coloured by its member's outcome:

- swell: ran to the case duration and never overturned (status ``completed``);
- breaking: ran to the duration and overturned (``broke``);
- unstable: the solver blew up (``unstable``);
- failed: it did not run through for another reason (``failed``); pending: not run yet.

Wave height goes up the map when it is swept. The seed paper's limits are drawn where
the swept keys allow: H above 0.5 m exploded in the paper; omega above 0.1 m per step
(c above 100 m/s at its dt of 0.001 s) was unrealistic. When two backends ran, a third
map shows where they disagree, above all where one held (swell or breaking) and the
other did not.

Writes ``stability.png`` and its data ``stability.csv`` into the sweep folder.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..sweep import status as S
from . import common as C

PNG, CSV = "stability.png", "stability.csv"
OUTCOMES = {S.COMPLETED: "swell", S.BROKE: "breaking", S.UNSTABLE: "unstable", S.FAILED: "failed",
            S.PENDING: "pending"}  # fmt: skip
OUTCOME_ORDER = ("swell", "breaking", "unstable", "failed", "pending")
OUTCOME_COLOURS = {"swell": "#6baed6", "breaking": "#31a354", "unstable": "#de2d26", "failed": "#969696",
                   "pending": "#ffffff"}  # fmt: skip
OUTCOME_LETTERS = {"swell": "S", "breaking": "B", "unstable": "U", "failed": "F", "pending": "."}
HELD = ("swell", "breaking")
# comparison of two backends per cell
AGREEMENT = ("same outcome", "both held, one broke", "only {a} held", "only {b} held", "neither held", "pending")
AGREEMENT_COLOURS = ("#f0f0f0", "#fed976", "#6baed6", "#fd8d3c", "#bdbdbd", "#ffffff")
# the seed paper's limits, by the last part of a wave key: (value, what the paper says)
PAPER_LIMITS = {
    "height": (0.5, "H > 0.5 m exploded in the paper"),
    "celerity": (100.0, "c > 100 m/s (omega > 0.1 at dt 0.001 s): unrealistic in the paper"),
    "omega": (0.1, "omega > 0.1 m per step (c > 100 m/s at dt 0.001 s): unrealistic in the paper"),
}


def outcome(status):
    """The map's outcome (swell, breaking, unstable, failed, pending) of a member status."""
    return OUTCOMES[status]


def agreement(a, b):
    """Index into ``AGREEMENT`` for the outcomes of one cell on two backends."""
    if "pending" in (a, b):
        return 5
    if a == b:
        return 0
    held_a, held_b = a in HELD, b in HELD
    if held_a and held_b:
        return 1
    if held_a:
        return 2
    if held_b:
        return 3
    return 4


def map_axes(ds):
    """The (x, y) dimensions of the maps; y is None for a one-parameter sweep.

    Raises:
        UserError: backend is zipped with other keys, or the sweep varies no
            parameter, or more than two.
    """
    axes = C.sweep_axes(ds)
    varied = C.varied_parameters(ds, "stability", "wave.0.height")
    if len(varied) > 2:
        raise UserError(f"a stability map draws one or two parameters; this sweep varies {len(varied)} "
                        f"({', '.join(varied)}): chart a sweep over at most two")  # fmt: skip
    if len(varied) == 1:
        return varied[0], None
    keys = dict(axes)
    heights = [d for d in varied if any(k.rsplit(".", 1)[-1] == "height" for k in keys[d])]
    y = heights[0] if heights else varied[1]
    return next(d for d in varied if d != y), y


def stability_data(sweep_dir):
    """The maps' data.

    Returns:
        (table, x, y, backends): the pandas DataFrame of cells with an ``outcome`` column
        (one row per backend and cell), the map dimensions (y None for one parameter) and
        the backends in sweep order.
    """
    ds, table, _ = C.load(sweep_dir)
    x, y = map_axes(ds)
    table["outcome"] = [outcome(s) for s in table["status"]]
    return table, x, y, list(ds[C.BACKEND].values)


def limit_position(values, limit):
    """Where ``limit`` falls on a categorical axis of ``values`` (cell centres at 0, 1, ...).

    Between two cells it is interpolated linearly in value; None when the values are not
    monotonic numbers or the limit lies outside them.
    """
    v = np.asarray(values)
    if v.dtype.kind not in "fiu" or v.size < 2:
        return None
    idx = np.arange(v.size, dtype=float)
    if np.all(np.diff(v) < 0):
        v, idx = v[::-1], idx[::-1]
    elif not np.all(np.diff(v) > 0):
        return None
    if not v[0] <= limit <= v[-1]:
        return None
    return float(np.interp(limit, v.astype(float), idx))


def _ticks(ds, dim):
    keys = dict(C.sweep_axes(ds))[dim]
    columns = [C.key_values(ds, dim, k) for k in keys]
    return [" / ".join(f"{c[i]:g}" if isinstance(c[i], (float, np.floating)) else str(c[i]) for c in columns)
            for i in range(ds.sizes[dim])], keys  # fmt: skip


def _limits(ds, dim):
    """[(position or None, label, the swept span)] of the paper's limits along one map dimension."""
    out = []
    for key in dict(C.sweep_axes(ds))[dim]:
        parts = key.split(".")
        if parts[0] == "wave" and parts[-1] in PAPER_LIMITS:
            value, label = PAPER_LIMITS[parts[-1]]
            values = np.abs(C.key_values(ds, dim, key).astype(float))
            span = f"{key} from {values.min():g} to {values.max():g}"
            out.append((limit_position(values, value), label, span))
    return out


def _grid(table, backend, x, y, values_x, values_y, column):
    """A (ny, nx) array of ``column`` for one backend."""
    sub = table[table[C.BACKEND] == backend]
    grid = np.empty((len(values_y) if y else 1, len(values_x)), dtype=object)
    for _, r in sub.iterrows():
        i = list(values_x).index(r[x])
        j = list(values_y).index(r[y]) if y else 0
        grid[j, i] = r[column]
    return grid


def _draw_map(ax, codes, letters, colours, ticks_x, ticks_y, labels):
    from matplotlib.colors import ListedColormap

    ax.imshow(codes, cmap=ListedColormap(colours), vmin=-0.5, vmax=len(colours) - 0.5, origin="lower",
              aspect="auto", interpolation="nearest")  # fmt: skip
    for (j, i), text in np.ndenumerate(letters):
        ax.text(i, j, text, ha="center", va="center", fontsize="small")
    ax.set_xticks(range(len(ticks_x)), ticks_x, rotation=45 if len(ticks_x) > 6 else 0, fontsize="small")
    ax.set_xlabel(labels[0])
    if ticks_y is None:
        ax.set_yticks([])
    else:
        ax.set_yticks(range(len(ticks_y)), ticks_y, fontsize="small")
        ax.set_ylabel(labels[1])


def _draw_limits(ax, limits_x, limits_y):
    """Draw the paper's limits that fall inside the map; returns the legend handles and the notes of the others."""
    from matplotlib.lines import Line2D

    handles, notes = [], []
    for limits, draw, style in ((limits_x, ax.axvline, "--"), (limits_y, ax.axhline, "-.")):
        for pos, label, span in limits:
            if pos is None:
                notes.append(f"{label}, outside the sweep's {span}")
            else:
                draw(pos, color="k", ls=style, lw=1.8)
                handles.append(Line2D([], [], color="k", ls=style, lw=1.8, label=label))
    return handles, notes


def chart_stability(sweep_dir):
    """Draw the stability maps of a sweep folder and write their data.

    Returns:
        Path of the PNG (its CSV lies next to it).

    Raises:
        UserError: no summary, or a sweep that does not map (see ``map_axes``).
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    sweep_dir = Path(sweep_dir)
    ds = C.load(sweep_dir)[0]
    table, x, y, backends = stability_data(sweep_dir)
    values_x = list(ds[x].values)
    values_y = list(ds[y].values) if y else []
    ticks_x, keys_x = _ticks(ds, x)
    ticks_y, keys_y = _ticks(ds, y) if y else (None, [])
    labels = (C.axis_label(keys_x), C.axis_label(keys_y) if y else "")
    limits_x, limits_y = _limits(ds, x), _limits(ds, y) if y else []
    panels = len(backends) + (1 if len(backends) == 2 else 0)
    height = 4.2 + 0.5 * max(len(values_y), 1)
    fig = Figure(figsize=(max(6.5, 0.7 * len(values_x) + 2.5) * panels, height), layout="constrained")
    axes = fig.subplots(1, panels, squeeze=False)[0]
    outcomes = {}
    for ax, backend in zip(axes, backends):
        grid = _grid(table, backend, x, y, values_x, values_y, "outcome")
        outcomes[backend] = grid
        codes = np.vectorize(OUTCOME_ORDER.index)(grid)
        letters = np.vectorize(OUTCOME_LETTERS.get)(grid)
        _draw_map(ax, codes, letters, [OUTCOME_COLOURS[o] for o in OUTCOME_ORDER], ticks_x, ticks_y, labels)
        limit_lines, notes = _draw_limits(ax, limits_x, limits_y)
        ax.set_title(f"{backend} backend")
    fig.legend(handles=[Patch(facecolor=OUTCOME_COLOURS[o], edgecolor="k", label=f"{OUTCOME_LETTERS[o]}: {o}")
                        for o in OUTCOME_ORDER] + limit_lines, loc="outside lower left", ncols=2 if panels > 1 else 1,
               fontsize="small")  # fmt: skip
    if len(backends) == 2:
        a, b = backends
        codes = np.vectorize(agreement)(outcomes[a], outcomes[b])
        names = [n.format(a=a, b=b) for n in AGREEMENT]
        letters = np.where(codes == 0, "", np.vectorize(lambda c: "!" if c in (2, 3) else "")(codes))
        _draw_map(axes[-1], codes, letters, AGREEMENT_COLOURS, ticks_x, ticks_y, labels)
        _draw_limits(axes[-1], limits_x, limits_y)
        axes[-1].set_title(f"{a} against {b}")
        fig.legend(handles=[Patch(facecolor=c, edgecolor="k", label=("! " if k in (2, 3) else "") + n)
                            for k, (c, n) in enumerate(zip(AGREEMENT_COLOURS, names))],
                   loc="outside lower right", ncols=2, fontsize="small")  # fmt: skip
        table["other_backend_outcome"] = [
            _grid(table, b if r[C.BACKEND] == a else a, x, y, values_x, values_y, "outcome")[
                (values_y.index(r[y]) if y else 0), values_x.index(r[x])] for _, r in table.iterrows()]  # fmt: skip
    name = ds.attrs.get("sweep_name", sweep_dir.name)
    width = int(fig.get_figwidth() * 11)
    fig.suptitle(f"{name}: outcome of each member" + ("\n" + textwrap.fill("; ".join(notes), width) if notes else ""),
                 fontsize="medium")  # fmt: skip
    png = sweep_dir / PNG
    fig.savefig(png, dpi=110)
    C.save_csv(table, sweep_dir / CSV)
    return png
