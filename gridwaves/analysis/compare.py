"""``gridwaves compare A.nc B.nc --out DIR``: two runs of one case, side by side.

Both files are first cut to the time window they share: a run stopped at 0.7 s and
its full run are compared over 0 to 0.7 s, every quantity included (measured over
each file's own length, the celerities of identical frames differed). Within it the
files are aligned in time (the frames of the one with fewer frames; the other is
interpolated linearly) and in space (identical grids are used as they are, otherwise
eta is interpolated onto the coarser grid). Per-wave quantities (crest path, celerity,
crest height), the breaking onset and the dam-break front are measured on each file's
own frames in the window and only then compared. Differences are b - a.

Writes into DIR: ``metrics.json`` (what ``compare_files`` returns), ``summary.md``
and the figures ``eta_xt.png``, ``crest_paths.png`` (cases with waves),
``gauges.png`` (cases with gauges) and ``front.png`` (cases with a water column).
"""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np

from ..errors import UserError
from ..output import names as N
from ..waves import load_waves
from .crest import celerity, crest_height, crest_path
from .dataset import case_of, open_output
from .dataset import seconds
from .differences import SAME_TIME, at_times, common_times, max_abs_difference, regrid_to_coarser, rms_difference
from .events import breaking_onset, dam_break_front

# backend settings: runs of one case on two backends differ here by design
BACKEND_TABLES = ("grid", "sph")
SHOWN_DIFFERENCES = 6


def case_differences(ds_a, ds_b):
    """Where the resolved cases of two files differ, ignoring the backend tables.

    Returns:
        List of (dotted key, value in a, value in b); empty for the same case.
    """
    tables = []
    for ds in (ds_a, ds_b):
        try:
            raw = tomllib.loads(ds.attrs["case"])
        except tomllib.TOMLDecodeError as exc:
            raise UserError(f"the case stored in {ds.encoding.get('source', 'a file')} is not valid TOML: {exc}") from None
        tables.append({k: v for k, v in raw.items() if k not in BACKEND_TABLES})
    out = []
    _diff(tables[0], tables[1], "", out)
    return out


def _diff(a, b, where, out):
    if isinstance(a, dict) and isinstance(b, dict):
        for key in sorted(set(a) | set(b), key=str):
            _diff(a.get(key), b.get(key), f"{where}.{key}" if where else str(key), out)
    elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b) and any(isinstance(v, dict) for v in a):
        for i, (va, vb) in enumerate(zip(a, b)):
            _diff(va, vb, f"{where}.{i}", out)
    elif a != b:
        out.append((where, a, b))


def _number(value):
    """A JSON-ready float: None for NaN or inf."""
    value = float(value)
    return value if math.isfinite(value) else None


def _numbers(values):
    return [_number(v) for v in np.asarray(values, dtype=float)]


def _pair(a, b):
    """{a, b, difference (b - a)} of two scalars."""
    return {"a": _number(a), "b": _number(b), "difference": _number(b - a)}


def _label(path, ds):
    return f"{Path(path).name} ({ds.attrs.get('backend', '?')})"


def compare_files(a, b, out_dir, allow_different_cases=False):
    """Compare two output files; write metrics, a summary and figures into ``out_dir``.

    Args:
        a, b: output files (NetCDF) of two runs.
        out_dir: folder for the results; created if missing.
        allow_different_cases: compare files whose cases differ (beyond [grid] and [sph]).

    Returns:
        The metrics, as written to ``metrics.json`` (module docstring; docs/output_format.md).

    Raises:
        UserError: a file is missing or not a gridwaves output, the cases differ (and
            ``allow_different_cases`` is off), the runs share no time, or ``out_dir``
            cannot be written.
    """
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    with open_output(a, series=True) as ds_a, open_output(b, series=True) as ds_b:
        for path, ds in ((a, ds_a), (b, ds_b)):
            if N.ETA not in ds:
                raise UserError(f"{path} has no eta: compare needs 'eta' in output.fields of the case")
        differences = case_differences(ds_a, ds_b)
        if differences and not allow_different_cases:
            shown = "; ".join(f"{k}: {va!r} vs {vb!r}" for k, va, vb in differences[:SHOWN_DIFFERENCES])
            more = f" and {len(differences) - SHOWN_DIFFERENCES} more" if len(differences) > SHOWN_DIFFERENCES else ""
            raise UserError(
                f"{a} and {b} are runs of different cases (beyond [grid] and [sph], they differ in {shown}{more}); "
                "compare two runs of one case, or pass --allow-different-cases"
            )
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--out {out}: cannot create the folder: {exc.strerror or exc}") from None
        ds_a, ds_b, spans = common_window((a, ds_a.load()), (b, ds_b.load()))
        metrics = _compare(a, b, ds_a, ds_b, differences, out, spans)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    (out / "summary.md").write_text(_summary(metrics))
    return metrics


def common_window(*files):
    """Each (path, dataset) cut to the simulated time all of them cover, gauge samples
    included; also returns each file's own span and the common one, {name: [start, end]} (s).

    Raises:
        UserError: a file holds no frame, or their spans do not overlap.
    """
    spans = {}
    for key, (path, ds) in zip("ab", files):
        t = seconds(ds)
        if t.size == 0 or not np.isfinite(t).all():
            raise UserError(f"{path} holds no frames with a valid time: nothing to compare")
        spans[key] = [float(t[0]), float(t[-1])]
    lo, hi = max(s[0] for s in spans.values()), min(s[1] for s in spans.values())
    if hi < lo - SAME_TIME:
        shown = " and ".join(f"{Path(p).name} {s[0]:g}..{s[1]:g} s" for (p, _), s in zip(files, spans.values()))
        raise UserError(f"the two files share no time: {shown}")
    cut = []
    for _, ds in files:
        keep = {}
        for dim in (N.TIME, N.MERGED_SERIES_TIME):
            if dim in ds.dims:
                t = seconds(ds, dim)
                keep[dim] = np.nonzero((t >= lo - SAME_TIME) & (t <= hi + SAME_TIME))[0]
        cut.append(ds.isel(keep))
    return (*cut, {**spans, "common": [lo, hi]})


def _compare(a, b, ds_a, ds_b, differences, out, spans):
    from . import figures  # matplotlib loads here, not with every import of gridwaves.analysis

    labels = (_label(a, ds_a), _label(b, ds_b))
    times = common_times(ds_a, ds_b)
    eta_a, eta_b, regridded = regrid_to_coarser(at_times(ds_a[N.ETA], times), at_times(ds_b[N.ETA], times))
    diff = abs(eta_b - eta_a)
    metrics = {
        "files": {"a": str(a), "b": str(b)},
        "backends": {"a": ds_a.attrs.get("backend"), "b": ds_b.attrs.get("backend")},
        "case_name": {"a": ds_a.attrs.get("case_name"), "b": ds_b.attrs.get("case_name")},
        "same_case": not differences,
        "case_differences": [{"key": k, "a": va, "b": vb} for k, va, vb in differences],
        "grid": {"identical": regridded is None, "regridded": regridded,
                 "cell_size": {k: case_of(ds).spec.domain.cell_size for k, ds in (("a", ds_a), ("b", ds_b))}},
        "time": {"start": _number(times[0]), "end": _number(times[-1]), "frames": int(times.size), "spans": spans},
        "eta": {
            "rms_difference": _number(rms_difference(eta_a, eta_b)),
            "max_abs_difference": _number(max_abs_difference(eta_a, eta_b)),
            "max_at": _where_max(diff),
            "rms_difference_by_time": _numbers(rms_difference(eta_a, eta_b, dim=[N.Y, N.X])),
        },
    }  # fmt: skip
    metrics["waves"] = _waves(ds_a, ds_b, times)
    metrics["breaking_onset"] = _breaking(ds_a, ds_b)
    metrics["dam_break_front"] = _fronts(ds_a, ds_b, times)
    metrics["gauges"], gauge_panels = _gauges(ds_a, ds_b)

    drawn = ["eta_xt.png"]
    crests = []
    for w, wave in zip(metrics["waves"], load_waves(case_of(ds_a))):
        cos = math.cos(math.radians(wave.direction))
        crests.append(tuple(wave.origin[0] + np.array(w["series"][f"position_{k}"], dtype=float) * cos
                            for k in "ab") + (w["name"],))  # fmt: skip
    figures.eta_xt(eta_a, eta_b, labels, crests, out / "eta_xt.png")
    if metrics["waves"]:
        figures.crest_paths(times, [_arrays(w["series"]) | {"name": w["name"]} for w in metrics["waves"]], labels,
                            out / "crest_paths.png")  # fmt: skip
        drawn.append("crest_paths.png")
    if gauge_panels:
        figures.series_pairs(gauge_panels, labels, "eta (m)", out / "gauges.png")
        drawn.append("gauges.png")
    front = metrics["dam_break_front"]
    if front is not None:
        s = _arrays(front["series"])
        figures.series_pairs([("surge front", times, s["front_a"], s["front_b"])], labels, "front x (m)",
                             out / "front.png")  # fmt: skip
        drawn.append("front.png")
    metrics["figures"] = drawn
    metrics["summary"] = "summary.md"
    return metrics


def _nanmax(da):
    values = np.asarray(da, dtype=float)
    return np.nanmax(values) if np.isfinite(values).any() else np.nan


def _arrays(series):
    return {k: np.array(v, dtype=float) for k, v in series.items()}


def _where_max(diff):
    """Time and place of the largest |b - a| of eta."""
    values = diff.transpose(N.TIME, N.Y, N.X).values
    if not np.isfinite(values).any():
        return None
    k, j, i = np.unravel_index(int(np.nanargmax(values)), values.shape)
    return {"time": _number(diff[N.TIME][k]), "x": _number(diff[N.X][i]), "y": _number(diff[N.Y][j])}


def _waves(ds_a, ds_b, times):
    n = min(len(load_waves(case_of(ds_a))), len(load_waves(case_of(ds_b))))
    out = []
    for i in range(n):
        pa, pb = (at_times(crest_path(ds, i), times) for ds in (ds_a, ds_b))
        # the highest crest on each file's own frames; interpolation in time would clip it
        native_a, native_b = crest_height(ds_a, i), crest_height(ds_b, i)
        ha, hb = at_times(native_a, times), at_times(native_b, times)
        ca, cb = (celerity(ds, i) for ds in (ds_a, ds_b))
        out.append({
            "index": i,
            "name": pa.attrs["wave"],
            "celerity": _pair(ca, cb),
            "celerity_samples": {"a": ca.attrs["samples"], "b": cb.attrs["samples"]},
            "crest_height_max": _pair(_nanmax(native_a), _nanmax(native_b)),
            "crest_position_rms_difference": _number(rms_difference(pa, pb)),
            "crest_position_max_abs_difference": _number(max_abs_difference(pa, pb)),
            "crest_height_rms_difference": _number(rms_difference(ha, hb)),
            "series": {"time": _numbers(times), "position_a": _numbers(pa), "position_b": _numbers(pb),
                       "height_a": _numbers(ha), "height_b": _numbers(hb)},
        })  # fmt: skip
    return out


def _onset(event):
    return None if event is None else {"time": event.time, "x": event.x, "y": event.y, "columns": event.columns}


def _breaking(ds_a, ds_b):
    """Breaking onset in each file, and how far apart (b - a)."""
    if N.CROSSINGS not in ds_a or N.CROSSINGS not in ds_b:
        return None
    ea, eb = breaking_onset(ds_a), breaking_onset(ds_b)
    both = ea is not None and eb is not None
    return {
        "a": _onset(ea),
        "b": _onset(eb),
        "time_difference": eb.time - ea.time if both else None,
        "position_difference": math.hypot(eb.x - ea.x, eb.y - ea.y) if both else None,
    }


def _fronts(ds_a, ds_b, times):
    """Dam-break front of both files at the common times, for cases with a water column."""
    if not case_of(ds_a).spec.column or N.H not in ds_a or N.H not in ds_b:
        return None
    fa, fb = (at_times(dam_break_front(ds), times) for ds in (ds_a, ds_b))
    return {
        "final": _pair(fa[-1], fb[-1]),
        "rms_difference": _number(rms_difference(fa, fb)),
        "max_abs_difference": _number(max_abs_difference(fa, fb)),
        "series": {"time": _numbers(times), "front_a": _numbers(fa), "front_b": _numbers(fb)},
    }


def _gauges(ds_a, ds_b):
    """Per gauge: RMS and largest difference of eta at common gauge times (same gauge positions only).

    Returns:
        (metrics per gauge, figure panels (title, times, eta a, eta b) per gauge).
    """
    if N.GAUGE_ETA not in ds_a or N.GAUGE_ETA not in ds_b:
        return [], []
    if ds_a.sizes[N.STATION] != ds_b.sizes[N.STATION] or not all(
        np.allclose(ds_a[c].values, ds_b[c].values) for c in (N.STATION_X, N.STATION_Y)
    ):
        return [], []
    times = common_times(ds_a, ds_b, dim=N.MERGED_SERIES_TIME)
    ga, gb = (at_times(ds[N.GAUGE_ETA], times, dim=N.MERGED_SERIES_TIME) for ds in (ds_a, ds_b))
    out, panels = [], []
    for k in range(ds_a.sizes[N.STATION]):
        va, vb = ga.isel({N.STATION: k}), gb.isel({N.STATION: k})
        name, x, y = str(ds_a[N.STATION_NAME].values[k]), float(ds_a[N.STATION_X][k]), float(ds_a[N.STATION_Y][k])
        out.append({"name": name, "x": x, "y": y, "rms_difference": _number(rms_difference(va, vb)),
                    "max_abs_difference": _number(max_abs_difference(va, vb))})  # fmt: skip
        panels.append((f"{name} at x = {x:g} m, y = {y:g} m", times, va.values, vb.values))
    return out, panels


def _fmt(value, unit="", digits=4):
    return "n/a" if value is None else f"{value:.{digits}g}{unit}"


def _spans_note(spans):
    if spans["a"] == spans["b"]:
        return ""
    (a0, a1), (b0, b1) = spans["a"], spans["b"]
    return f" (a runs {_fmt(a0)} to {_fmt(a1)} s, b {_fmt(b0)} to {_fmt(b1)} s)"


def _summary(m):
    """The short markdown report of a comparison."""
    a, b = m["files"]["a"], m["files"]["b"]
    lines = [
        f"# Comparison: {Path(a).name} vs {Path(b).name}",
        "",
        f"- a: `{a}` ({m['backends']['a']}), b: `{b}` ({m['backends']['b']}); differences are b - a.",
        f"- case: {m['case_name']['a']}" + ("" if m["same_case"] else
            f" vs {m['case_name']['b']}, **different cases** ({len(m['case_differences'])} keys differ)"),
        f"- time: {_fmt(m['time']['start'])} to {_fmt(m['time']['end'])} s, {m['time']['frames']} common frames; "
        "every quantity below is measured over this common window only"
        + _spans_note(m["time"]["spans"]),
        "- grid: " + ("identical" if m["grid"]["identical"] else f"different; {m['grid']['regridded']} was "
                      "interpolated onto the coarser grid"),
        "",
        "| quantity | a | b | b - a |",
        "| --- | --- | --- | --- |",
        f"| eta RMS difference | | | {_fmt(m['eta']['rms_difference'], ' m')} |",
        f"| eta max abs difference | | | {_fmt(m['eta']['max_abs_difference'], ' m')} |",
    ]  # fmt: skip
    for w in m["waves"]:
        c, h = w["celerity"], w["crest_height_max"]
        lines.append(f"| {w['name']}: celerity (m/s) | {_fmt(c['a'])} | {_fmt(c['b'])} | {_fmt(c['difference'])} |")
        lines.append(f"| {w['name']}: max crest height (m) | {_fmt(h['a'])} | {_fmt(h['b'])} | "
                     f"{_fmt(h['difference'])} |")  # fmt: skip
        lines.append(f"| {w['name']}: crest position RMS difference | | | "
                     f"{_fmt(w['crest_position_rms_difference'], ' m')} |")  # fmt: skip
    brk = m["breaking_onset"]
    if brk is not None:
        ta, tb = (None if brk[k] is None else brk[k]["time"] for k in "ab")
        xa, xb = (None if brk[k] is None else brk[k]["x"] for k in "ab")
        lines.append(f"| breaking onset time (s) | {_fmt(ta)} | {_fmt(tb)} | {_fmt(brk['time_difference'])} |")
        lines.append(f"| breaking onset x (m) | {_fmt(xa)} | {_fmt(xb)} | {_fmt(brk['position_difference'])} |")
    front = m["dam_break_front"]
    if front is not None:
        f = front["final"]
        lines.append(f"| front x at the last common frame (m) | {_fmt(f['a'])} | {_fmt(f['b'])} | "
                     f"{_fmt(f['difference'])} |")  # fmt: skip
    for g in m["gauges"]:
        lines.append(f"| {g['name']} (x = {g['x']:g} m): eta RMS / max difference | | | "
                     f"{_fmt(g['rms_difference'], ' m')} / {_fmt(g['max_abs_difference'], ' m')} |")  # fmt: skip
    lines += ["", "Figures: " + ", ".join(f"[{f}]({f})" for f in m["figures"]) + ". All numbers: `metrics.json`.", ""]
    return "\n".join(lines)
