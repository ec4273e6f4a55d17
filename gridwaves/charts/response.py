"""Response maps of a sweep: ``gridwaves chart response SWEEP_DIR``.

What the water did with each member's first wave (``gridwaves.analysis.measure_response``,
recorded in the summary, or measured from the member's file where the record predates
it), drawn as maps over the sweep's parameters: crest speed, crest height, where and
when it broke, and its breaker type.

- The map's x axis is the forcing speed when it is swept (``celerity`` or ``omega``),
  labelled as the Froude number c / sqrt(g d) and in m/s, with F = 1 (the shallow-water
  speed) marked; else the first swept parameter. The y axis is the wave height when it
  is swept, labelled as H / d and in m; else the next swept parameter.
- Any further swept parameter (``lambda_x``, ``lambda_z``, the cell size) gives one row of
  maps per value, per backend.
- Each measure has one colour scale over all rows, so that rows compare by eye.
- When the cell size (``domain.cell_size``) is swept, the maps at each size are compared
  cell by cell with the next finer one: the largest differences of each measure, and
  how many cells change breaker type, go into the title and ``response_convergence.csv``.

Writes ``response.png`` and its data ``response.csv`` into the sweep folder.
"""

from __future__ import annotations

import itertools
import math
import textwrap
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..sweep import status as S
from ..sweep.summary import RESPONSE
from . import common as C
from .stability import limit_position

PNG, CSV, CONVERGENCE_CSV = "response.png", "response.csv", "response_convergence.csv"
SPEED_KEYS = ("celerity", "omega")
RESOLUTION_KEY = "domain.cell_size"
# the maps, in order: summary variable -> panel title
MEASURES = {"crest_speed": "crest speed (m/s)", "crest_height": "crest height (m)", "break_x": "break x (m)",
            "break_t": "break time (s)", "breaker_type": "breaker type"}  # fmt: skip
TYPE_COLOURS = {"plunging": "#08519c", "spilling": "#6baed6", "surging": "#31a354", "none": "#f0f0f0",
                "": "#ffffff"}  # fmt: skip
TYPE_LETTERS = {"plunging": "P", "spilling": "S", "surging": "R", "none": "-", "": "x"}


def _last(key):
    return key.rsplit(".", 1)[-1]


def map_layout(ds):
    """(x, y, rows): the map dimensions (y None for one parameter) and the further swept ones.

    Raises:
        UserError: backend is zipped with other keys, or the sweep varies no parameter.
    """
    varied = C.varied_parameters(ds, "response", "wave.0.celerity")
    keys = dict(C.sweep_axes(ds))

    def first(names):
        return next((d for d in varied if any(_last(k) in names for k in keys[d]) and RESOLUTION_KEY not in keys[d]),
                    None)  # fmt: skip

    x = first(SPEED_KEYS)
    rest = [d for d in varied if d != x]
    y = first(("height",)) if first(("height",)) in rest else None
    rest = [d for d in rest if d != y]
    # the cell size makes rows, never a map axis, so that a convergence sweep reads as maps side by side
    plain = [d for d in rest if RESOLUTION_KEY not in keys[d]]
    if x is None and plain:
        x = plain.pop(0)
    if y is None and plain:
        y = plain.pop(0)
    if x is None:
        x, y = rest[0], None
    rows = [d for d in varied if d not in (x, y)]
    return x, y, rows


def _member_wave(sweep_dir, file):
    """The first wave of a member's resolved case (``gridwaves.waves.Wave``): from its case file
    in the sweep folder, else from its output file; None when neither is there."""
    from ..analysis.dataset import case_of
    from ..case import load_case
    from ..waves import load_waves

    case_file, output = (sweep_dir / file).with_suffix(".toml"), sweep_dir / file
    if case_file.is_file():
        case = load_case(case_file)
    elif output.is_file():
        import xarray as xr

        with xr.open_dataset(output) as ds:
            case = case_of(ds)
    else:
        return None
    waves = load_waves(case)
    if not waves:
        raise UserError(f"the members of {sweep_dir} have no [[wave]]: response maps chart what a wave does")
    return waves[0]


def _forcing(table, sweep_dir):
    """Columns of the forcing of each member's first wave: celerity, Froude number, H, H / d, lambdas."""
    waves = {f: _member_wave(sweep_dir, f) for f in dict.fromkeys(table["file"])}
    columns = {"celerity": lambda w: w.celerity, "froude": lambda w: w.celerity / math.sqrt(w.gravity * w.depth),
               "height": lambda w: w.height, "height_ratio": lambda w: w.height / w.depth,
               "lambda_x": lambda w: w.lambda_x, "lambda_z": lambda w: w.lambda_z}  # fmt: skip
    for name, get in columns.items():
        table[name] = [np.nan if waves[f] is None else get(waves[f]) for f in table["file"]]


def _fill_measures(table, sweep_dir):
    """Measure, from their files, finished members whose record holds no response."""
    import xarray as xr

    from ..analysis.response import measure_response

    todo = table["status"].isin([S.COMPLETED, S.BROKE]) & (table["breaker_type"] == "")
    for i in np.nonzero(todo.values)[0]:
        path = sweep_dir / table["file"].iloc[i]
        if not path.is_file():
            continue
        with xr.open_dataset(path) as ds:
            r = measure_response(ds).as_record()
        table.loc[table.index[i], "breaker_type"] = r["breaker_type"]
        for name in RESPONSE:
            table.loc[table.index[i], name] = np.nan if r[name] is None else r[name]


def response_data(sweep_dir):
    """The maps' data.

    Returns:
        (table, x, y, rows, backends): one row per backend and cell, with the response
        measures (NaN and an empty breaker type where the member did not run through) and
        the forcing of its first wave: ``celerity`` (m/s), ``froude`` (c / sqrt(g d)),
        ``height`` (m), ``height_ratio`` (H / d), ``lambda_x``, ``lambda_z``; the map and
        row dimensions and the backends in sweep order.
    """
    sweep_dir = Path(sweep_dir)
    ds, table, _ = C.load(sweep_dir)
    x, y, rows = map_layout(ds)
    finished = table["status"].isin([S.COMPLETED, S.BROKE])
    table["breaker_type"] = table["breaker_type"].fillna("").astype(str).where(finished, "")
    _fill_measures(table, sweep_dir)
    for name in RESPONSE:
        table[name] = table[name].where(finished)
    _forcing(table, sweep_dir)
    return table, x, y, rows, list(ds[C.BACKEND].values)


def _ticks(ds, table, dim):
    """Tick labels of one map dimension: Froude number and m/s for a speed, H / d and m for a height."""
    keys = dict(C.sweep_axes(ds))[dim]
    labels = []
    known = table.dropna(subset=["celerity"])
    for value in ds[dim].values:
        same = known[known[dim] == value]
        if same.empty:  # no member of this column has a case to read
            labels.append(f"{value:g}" if isinstance(value, (float, np.floating)) else str(value))
            continue
        r = same.iloc[0]
        if any(_last(k) in SPEED_KEYS for k in keys):
            labels.append(f"{r['froude']:.2f}\n{r['celerity']:.2f}")
        elif any(_last(k) == "height" for k in keys):
            labels.append(f"{r['height_ratio']:.2f}\n{r['height']:.3g}")
        else:
            labels.append(f"{value:g}" if isinstance(value, (float, np.floating)) else str(value))
    if any(_last(k) in SPEED_KEYS for k in keys):
        return labels, "F = c / sqrt(g d); c (m/s) below"
    if any(_last(k) == "height" for k in keys):
        return labels, "H / d; H (m) below"
    return labels, C.axis_label(keys)


def _grid(sub, x, y, values_x, values_y, column):
    grid = np.full((len(values_y) if y else 1, len(values_x)), np.nan, dtype=object)
    for _, r in sub.iterrows():
        grid[values_y.index(r[y]) if y else 0, values_x.index(r[x])] = r[column]
    return grid


def _draw(ax, grid, measure, ticks_x, ticks_y, labels, froude_one, limits):
    from matplotlib.colors import ListedColormap

    if measure == "breaker_type":
        kinds = list(TYPE_COLOURS)
        codes = np.vectorize(lambda v: kinds.index(v if isinstance(v, str) else ""))(grid)
        ax.imshow(codes, cmap=ListedColormap(list(TYPE_COLOURS.values())), vmin=-0.5, vmax=len(kinds) - 0.5,
                  origin="lower", aspect="auto", interpolation="nearest")  # fmt: skip
        text = np.vectorize(lambda v: TYPE_LETTERS[v if isinstance(v, str) else ""])(grid)
        image = None
    else:
        values = grid.astype(float)
        image = ax.imshow(values, cmap="viridis", origin="lower", aspect="auto", interpolation="nearest",
                          vmin=limits[0], vmax=limits[1])  # fmt: skip
        text = np.vectorize(lambda v: "" if not np.isfinite(v) else f"{v:.2f}")(values)
    for (j, i), t in np.ndenumerate(text):
        ax.text(i, j, t, ha="center", va="center", fontsize="x-small",
                color="w" if measure == "breaker_type" and t == "P" else "k")  # fmt: skip
    ax.set_xticks(range(len(ticks_x)), ticks_x, fontsize="x-small")
    ax.set_xlabel(labels[0], fontsize="small")
    if ticks_y is None:
        ax.set_yticks([])
    else:
        ax.set_yticks(range(len(ticks_y)), ticks_y, fontsize="x-small")
        ax.set_ylabel(labels[1], fontsize="small")
    if froude_one is not None:
        ax.axvline(froude_one, color="r", ls="--", lw=1.0, alpha=0.7)
    return image


def convergence(table, axes, backends):
    """Per backend and cell size, the largest differences of each measure to the next finer size.

    Args:
        table: ``response_data``'s table.
        axes: the summary's dimensions and the keys each sets (``common.sweep_axes``); the
            one that sets ``domain.cell_size`` is compared, the others name a map cell.
        backends: the backends.

    Returns:
        A DataFrame with ``backend``, ``cell_size``, ``finer_cell_size``, ``cells`` (map
        cells both ran through), ``max_abs_<measure>`` of each number and ``type_changes``;
        empty when the cell size is not swept.
    """
    import pandas as pd

    if RESOLUTION_KEY not in table or table[RESOLUTION_KEY].nunique() < 2:
        return pd.DataFrame()
    same = [d for d, keys in axes if d != C.BACKEND and RESOLUTION_KEY not in keys]
    out = []
    sizes = sorted({float(v) for v in table[RESOLUTION_KEY]}, reverse=True)
    for backend, (coarse, fine) in itertools.product(backends, zip(sizes, sizes[1:])):
        a = table[(table[C.BACKEND] == backend) & (table[RESOLUTION_KEY] == coarse)]
        b = table[(table[C.BACKEND] == backend) & (table[RESOLUTION_KEY] == fine)]
        both = a.merge(b, on=same, suffixes=("", "_finer"))
        ran = both[(both["breaker_type"] != "") & (both["breaker_type_finer"] != "")]
        row = {"backend": backend, "cell_size": coarse, "finer_cell_size": fine, "cells": len(ran)}
        for name in MEASURES:
            if name != "breaker_type":
                diff = (ran[name] - ran[f"{name}_finer"]).abs()
                row[f"max_abs_{name}"] = float(diff.max()) if diff.notna().any() else math.nan
        row["type_changes"] = int((ran["breaker_type"] != ran["breaker_type_finer"]).sum())
        out.append(row)
    return pd.DataFrame(out)


def chart_response(sweep_dir):
    """Draw the response maps of a sweep folder and write their data.

    Returns:
        Path of the PNG (its CSV lies next to it).

    Raises:
        UserError: no summary, no finished member, or a sweep that does not map.
    """
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    sweep_dir = Path(sweep_dir)
    ds = C.load(sweep_dir)[0]
    table, x, y, rows, backends = response_data(sweep_dir)
    C.require_rows(C.finished(table), "a response map", sweep_dir)
    values_x = list(ds[x].values)
    values_y = list(ds[y].values) if y else []
    ticks_x, label_x = _ticks(ds, table, x)
    ticks_y, label_y = _ticks(ds, table, y) if y else (None, "")
    row_values = list(itertools.product(*(list(ds[d].values) for d in rows)))
    froude_one = None
    if any(_last(k) in SPEED_KEYS for k in dict(C.sweep_axes(ds))[x]):
        froude = [table[table[x] == v]["froude"].max() for v in values_x]
        froude_one = limit_position(froude, 1.0)
    panels = [(b, combo) for b in backends for combo in row_values]
    # one colour scale per measure over every row, so that rows (backends, cell sizes) compare by eye
    limits = {m: (table[m].min(), table[m].max()) if m != "breaker_type" and table[m].notna().any() else (None, None)
              for m in MEASURES}  # fmt: skip
    fig = Figure(figsize=(3.1 * len(MEASURES) + 1.0, (1.6 + 0.35 * max(len(values_y), 1)) * len(panels) + 1.6),
                 layout="constrained")  # fmt: skip
    axes = fig.subplots(len(panels), len(MEASURES), squeeze=False)
    for (backend, combo), ax_row in zip(panels, axes):
        sub = table[table[C.BACKEND] == backend]
        for d, v in zip(rows, combo):
            sub = sub[sub[d] == v]
        where = ", ".join(f"{d} = {v:g}" if isinstance(v, (float, np.floating)) else f"{d} = {v}"
                          for d, v in zip(rows, combo))  # fmt: skip
        for ax, (measure, title) in zip(ax_row, MEASURES.items()):
            image = _draw(ax, _grid(sub, x, y, values_x, values_y, measure), measure, ticks_x, ticks_y,
                          (label_x, label_y), froude_one, limits[measure])  # fmt: skip
            if image is not None:
                fig.colorbar(image, ax=ax, shrink=0.8)
            ax.set_title(f"{backend}: {title}" + (f"\n{where}" if where else ""), fontsize="small")
    names = {k: k or "not run through (pending, unstable, failed)" for k in TYPE_COLOURS}
    handles = [Patch(facecolor=c, edgecolor="k", label=f"{TYPE_LETTERS[k]}: {names[k]}")
               for k, c in TYPE_COLOURS.items()]  # fmt: skip
    if froude_one is not None:
        from matplotlib.lines import Line2D

        handles.append(Line2D([], [], color="r", ls="--", label="F = 1: c = sqrt(g d)"))
    fig.legend(handles=handles, loc="outside lower center", ncols=len(handles), fontsize="small")
    conv = convergence(table, C.sweep_axes(ds), backends)
    notes = []
    for _, r in conv.iterrows():
        notes.append(f"{r['backend']} {r['cell_size']:g} m vs {r['finer_cell_size']:g} m: crest speed within "
                     f"{r['max_abs_crest_speed']:.2f} m/s, height {r['max_abs_crest_height']:.3f} m, "
                     f"break x {r['max_abs_break_x']:.2f} m, {r['type_changes']} of {r['cells']} types change")
    name = ds.attrs.get("sweep_name", sweep_dir.name)
    title = f"{name}: what the water did with wave 0"
    if notes:
        title += "\n" + textwrap.fill("; ".join(notes), int(fig.get_figwidth() * 12))
    fig.suptitle(title, fontsize="medium")
    png = sweep_dir / PNG
    fig.savefig(png, dpi=100)
    C.save_csv(table, sweep_dir / CSV)
    if not conv.empty:
        C.save_csv(conv, sweep_dir / CONVERGENCE_CSV)
    return png
