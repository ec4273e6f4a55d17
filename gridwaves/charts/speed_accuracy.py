"""Speed against accuracy of a resolution sweep: ``gridwaves chart speed-accuracy SWEEP_DIR``.

For every member that ran to the case duration, the cost is its wall-clock seconds per
simulated second (``wall_per_simulated_second``: from the second frame on, so kernel
compilation is left out) and the error depends on the case:

- a dam break (the base case has a ``[[column]]`` and no wave): the largest
  ``|Z_sim / Z_exp - 1|`` against Martin & Moyce (1952), as
  ``gridwaves.analysis.validation.martin_moyce_errors`` gives it;
- a wave case: the RMS of the eta difference to the finest run of the same backend
  (smallest cell, or smallest particle spacing for SPH), on common times, the finer
  file regridded to the coarser grid (``gridwaves.analysis.differences``); and, when
  both backends ran, to the other backend's finest run.

Runs are compared within groups: members that agree on every axis except the
resolution (``domain.cell_size``, ``sph.spacing``) and the backend. Each panel marks the
Pareto front: the runs that no other run beats on both cost and error. A finest run is
its own reference (error 0): it is drawn as a vertical line at its cost, not a point.

Writes ``speed_accuracy.png`` and its data ``speed_accuracy.csv`` into the sweep folder.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..sweep.summary import open_summary
from . import common as C

RESOLUTION_KEYS = ("domain.cell_size", "sph.spacing")
PNG, CSV = "speed_accuracy.png", "speed_accuracy.csv"


def pareto_front(cost, error):
    """Which points no other point dominates (lower or equal on both, lower on one).

    Args:
        cost, error: equal-length sequences; a point with a non-finite value takes no part.

    Returns:
        Boolean array, True on the front.
    """
    cost, error = np.asarray(cost, dtype=float), np.asarray(error, dtype=float)
    ok = np.isfinite(cost) & np.isfinite(error)
    front = np.zeros(cost.shape, dtype=bool)
    for i in np.nonzero(ok)[0]:
        no_worse = ok & (cost <= cost[i]) & (error <= error[i])
        better = (cost < cost[i]) | (error < error[i])
        front[i] = not np.any(no_worse & better)
    return front


def dam_break_error(T, Z):
    """Largest ``|Z_sim / Z_exp - 1|`` against Martin & Moyce (1952) (``martin_moyce_errors``).

    Returns:
        The error (a fraction); NaN when the run does not reach the last T needed.
    """
    from ..analysis.validation import martin_moyce_errors

    _, error = martin_moyce_errors(T, Z)
    return float(np.max(np.abs(error))) if np.all(np.isfinite(error)) else math.nan


def resolution(case, backend):
    """The resolution a run was made at (m): the cell for the grid, the particle spacing for SPH."""
    if backend == "sph":
        return case.sph_spacing
    return case.spec.domain.cell_size


def rms_eta_difference(path_a, path_b):
    """RMS of eta(b) - eta(a) on common times, the finer file regridded to the coarser grid (m)."""
    from ..analysis.dataset import open_output
    from ..analysis.differences import at_times, common_times, regrid_to_coarser, rms_difference

    with open_output(path_a) as a, open_output(path_b) as b:
        times = common_times(a, b)
        eta_a, eta_b, _ = regrid_to_coarser(at_times(a["eta"], times), at_times(b["eta"], times))
        return float(rms_difference(eta_a.load(), eta_b.load()))


def _mode(case):
    if case.spec.wave:
        return "wave"
    if case.spec.column:
        return "dam_break"
    raise UserError("speed-accuracy compares a dam break (a case with a [[column]]) against Martin & Moyce, or a "
                    "wave case (with a [[wave]]) against its finest run; this sweep's case has neither")  # fmt: skip


def _groups(ds):
    """The dimensions that tell runs apart beyond resolution and backend."""
    return [dim for dim, keys in C.sweep_axes(ds) if keys != [C.BACKEND] and not set(keys) & set(RESOLUTION_KEYS)]


def speed_accuracy_data(sweep_dir):
    """The chart's data: one row per run of the sweep.

    Returns:
        (pandas DataFrame, mode) with mode ``dam_break`` or ``wave``. Columns: group,
        member, backend, device, status, cell_size, sph_spacing, resolution (m),
        wall_per_simulated_second, wall_clock (s), simulated_time (s), error,
        reference (the run it is measured against: ``Martin & Moyce 1952`` or a
        member id), error_vs_other_backend, other_reference, pareto (on the front of its
        group's panel), pareto_vs_other_backend. NaN or empty where a value does not apply.

    Raises:
        UserError: no summary, no run finished, or a case that is neither a dam break nor a wave.
    """
    import pandas as pd

    from ..analysis.dataset import case_of, open_output
    from ..analysis.events import dam_break_front
    from ..analysis.validation import nondimensional_front

    ds, table, sweep_dir = C.load(sweep_dir)
    group_dims = _groups(ds)
    table = table.drop_duplicates("member")
    table["group"] = [", ".join(f"{d}={row[d]}" for d in group_dims) for _, row in table.iterrows()]
    runs = C.finished(table)
    C.require_rows(runs, "speed against accuracy", sweep_dir)

    rows, mode = [], None
    for _, r in table.iterrows():
        row = {"group": r["group"], "member": r["member"], "backend": r[C.BACKEND], "device": r["device"],
               "status": r["status"], "reason": r["reason"], "file": r["file"],
               "wall_per_simulated_second": r["wall_per_simulated_second"], "wall_clock": r["wall_clock"],
               "simulated_time": r["simulated_time"], "cell_size": math.nan, "sph_spacing": math.nan,
               "resolution": math.nan, "error": math.nan, "reference": "", "error_vs_other_backend": math.nan,
               "other_reference": ""}  # fmt: skip
        if r["member"] in set(runs["member"]):
            with open_output(sweep_dir / r["file"]) as f:
                case = case_of(f)
                mode = mode or _mode(case)
                if mode == "dam_break":
                    T, Z = nondimensional_front(dam_break_front(f), case)
                    row.update(error=dam_break_error(T, Z), reference="Martin & Moyce 1952")
            row.update(cell_size=case.spec.domain.cell_size, resolution=resolution(case, row["backend"]),
                       sph_spacing=resolution(case, "sph") if row["backend"] == "sph" else math.nan)  # fmt: skip
        rows.append(row)
    data = pd.DataFrame(rows)
    if mode == "wave":
        _wave_errors(data, sweep_dir)
    data["pareto"] = False
    data["pareto_vs_other_backend"] = False
    for _, idx in data.groupby("group").groups.items():
        sub = data.loc[idx]
        data.loc[idx, "pareto"] = pareto_front(sub["wall_per_simulated_second"], _positive(sub["error"]))
        data.loc[idx, "pareto_vs_other_backend"] = pareto_front(sub["wall_per_simulated_second"],
                                                                _positive(sub["error_vs_other_backend"]))
    return data, mode


def _positive(errors):
    # a reference's own error is 0 by construction: it takes no part in the front
    e = np.asarray(errors, dtype=float)
    return np.where(e > 0, e, np.nan)


def _wave_errors(data, sweep_dir):
    """Fill error (to the finest run of the same backend) and error_vs_other_backend in place."""
    done = data["resolution"].notna()
    for _, idx in data[done].groupby("group").groups.items():
        sub = data.loc[idx]
        finest = {b: sub.loc[g["resolution"].idxmin()] for b, g in sub.groupby("backend")}
        for i in idx:
            row = data.loc[i]
            ref = finest[row["backend"]]
            if ref["member"] == row["member"]:
                data.loc[i, ["error", "reference"]] = [0.0, ref["member"]]
            else:
                data.loc[i, ["error", "reference"]] = [rms_eta_difference(sweep_dir / ref["file"],
                                                                          sweep_dir / row["file"]), ref["member"]]
            others = [b for b in finest if b != row["backend"]]
            if others:
                other = finest[others[0]]
                data.loc[i, ["error_vs_other_backend", "other_reference"]] = [
                    rms_eta_difference(sweep_dir / other["file"], sweep_dir / row["file"]), other["member"]]


def _scale(ax, axis, values):
    # log only where the values span a decade; a narrow range reads better on a linear axis
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    if v.size and v.max() / v.min() >= 10:
        from matplotlib.ticker import FuncFormatter

        (ax.set_xscale if axis == "x" else ax.set_yscale)("log")
        plain = FuncFormatter(lambda value, _: f"{value:g}")
        which = ax.xaxis if axis == "x" else ax.yaxis
        which.set_major_formatter(plain)
        which.set_minor_formatter(plain)


def _draw_panel(ax, sub, column, pareto_column, refs, ylabel):
    for backend, g in sub.groupby("backend"):
        colour, marker = C.BACKEND_COLOURS.get(backend, "k"), C.BACKEND_MARKERS.get(backend, "^")
        pts = g[g[column] > 0]
        what = "particle spacing" if backend == "sph" else "cell size"
        ax.scatter(pts["wall_per_simulated_second"], pts[column], color=colour, marker=marker, s=40, zorder=3,
                   label=f"{backend} (labelled by {what})")  # fmt: skip
        for _, p in pts.iterrows():
            ax.annotate(f"{p['resolution'] * 1000:g} mm", (p["wall_per_simulated_second"], p[column]),
                        textcoords="offset points", xytext=(5, 4), fontsize="x-small")  # fmt: skip
    for backend, ref in refs:
        ax.axvline(ref["wall_per_simulated_second"], color=C.BACKEND_COLOURS.get(backend, "k"), ls=":", lw=1.2,
                   label=f"{backend} finest ({ref['resolution'] * 1000:g} mm): the reference")  # fmt: skip
    front = sub[sub[pareto_column]].sort_values("wall_per_simulated_second")
    if len(front):
        ax.plot(front["wall_per_simulated_second"], front[column], color="k", lw=1, drawstyle="steps-post",
                zorder=2, label="Pareto front")  # fmt: skip
        ax.scatter(front["wall_per_simulated_second"], front[column], s=140, facecolors="none", edgecolors="k",
                   zorder=4)  # fmt: skip
    _scale(ax, "x", sub["wall_per_simulated_second"])
    _scale(ax, "y", sub[column])
    ax.set_xlabel("wall-clock s per simulated s")
    ax.set_ylabel(ylabel)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="x-small")


def chart_speed_accuracy(sweep_dir):
    """Draw the speed-against-accuracy chart of a sweep folder and write its data.

    Returns:
        Path of the PNG (its CSV lies next to it).

    Raises:
        UserError: see ``speed_accuracy_data``.
    """
    from matplotlib.figure import Figure

    sweep_dir = Path(sweep_dir)
    data, mode = speed_accuracy_data(sweep_dir)
    name = open_summary(sweep_dir).attrs.get("sweep_name", sweep_dir.name)
    runs = data[data["resolution"].notna()]
    groups = list(dict.fromkeys(runs["group"]))
    both = mode == "wave" and runs["backend"].nunique() > 1
    fig = Figure(figsize=(7.5 * (2 if both else 1), 5.5 * len(groups)), layout="constrained")
    axes = fig.subplots(len(groups), 2 if both else 1, squeeze=False)
    for row, group in zip(axes, groups):
        sub = runs[runs["group"] == group]
        if mode == "dam_break":
            _draw_panel(row[0], sub, "error", "pareto", [],
                        "max |Z_sim/Z_exp - 1| for 0.5 <= T <= 3 (Martin & Moyce 1952)")  # fmt: skip
        else:
            refs = [(b, g.loc[g["resolution"].idxmin()]) for b, g in sub.groupby("backend")]
            _draw_panel(row[0], sub, "error", "pareto", refs, "RMS eta difference to the finest run, same backend (m)")
            if both:
                _draw_panel(row[1], sub, "error_vs_other_backend", "pareto_vs_other_backend", [],
                            "RMS eta difference to the other backend's finest run (m)")  # fmt: skip
                row[1].set_title("against the other backend" + (f" ({group})" if group else ""))
        row[0].set_title(("against Martin & Moyce" if mode == "dam_break" else "convergence") +
                         (f" ({group})" if group else ""))  # fmt: skip
    missing = data[data["resolution"].isna() | ((mode == "dam_break") & data["error"].isna())]
    note = ""
    if len(missing):
        counts = missing["status"].value_counts()
        note = "\nnot drawn: " + ", ".join(f"{n} {s}" for s, n in counts.items()) + " (see the CSV)"
    devices = ", ".join(sorted({d for d in runs["device"] if d}))
    fig.suptitle(f"{name}: speed against accuracy" + (f" on {devices}" if devices else "") + note)
    png = sweep_dir / PNG
    fig.savefig(png, dpi=110)
    C.save_csv(data, sweep_dir / CSV)
    return png
