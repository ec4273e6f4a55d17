"""A first guess from a response map: ``gridwaves calibrate --from SWEEP_DIR``.

A response-map sweep (docs/response.md) runs a case over axes of wave parameters and
keeps, per member, what wave 0 did (``crest_speed``, ``crest_height`` (its peak),
``break_x``, ``break_t``, ``breaker_type``; ``gridwaves.sweep.summary``). Its summary is
read as a table from the moved parameters to those measures:

- each moved parameter of wave 0 is found among the map's coordinates by its case key
  (``wave.0.height``, ``wave.0.celerity``, or ``wave.0.omega`` times the case's
  ``omega_dt``); the map's other axes are held at the cell nearest to the case (the
  backend at the calibration's);
- the targets the map measures (wave 0's, a crest height only as the peak, without
  ``@x``) give each cell a misfit, the sum of squared residuals in tolerances;
- the best cell is the guess; along a single moved axis, the guess is interpolated
  linearly between the best cell and the neighbour on the target's other side.

Moved parameters the map does not sweep keep their case value.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import UserError

MAP_VARIABLES = {"crest_height": "crest_height", "crest_speed": "crest_speed", "break_x": "break_x",
                 "break_t": "break_t", "breaker": "breaker_type"}  # fmt: skip


def _coordinate(ds, p, case):
    """(dimension, values as the parameter counts them) of parameter ``p`` in the map, or None."""
    keys = {p.key: 1.0}
    if p.name == "celerity":
        table = case.raw["wave"][p.wave]
        if "omega_dt" in table:
            keys[f"wave.{p.wave}.omega"] = 1.0 / table["omega_dt"]
    for key, factor in keys.items():
        if key in ds.coords and ds[key].ndim == 1:
            return ds[key].dims[0], np.asarray(ds[key].values, dtype=float) * factor
    return None


def _held(ds, dims, case, backend):
    """Index of the cell nearest to the case along every axis that no moved parameter sweeps."""
    from ..sweep.spec import check_key_path

    tree = case.spec.model_dump()
    index = {}
    for dim in ds["status"].dims:
        if dim in dims:
            continue
        labels = list(ds[dim].values)
        if dim == "backend":
            if backend not in labels:
                raise UserError(f"--from: the map has no {backend} runs (its backends: {', '.join(map(str, labels))})")
            index[dim] = labels.index(backend)
            continue
        value = None
        try:
            check_key_path(tree, dim, "--from")
            node = tree
            for part in dim.split("."):
                node = node[int(part)] if part.isdigit() else node[part]
            value = node
        except UserError:
            pass  # a zipped group or a key this case lacks: its first entry
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            index[dim] = int(np.argmin(np.abs(np.asarray(labels, dtype=float) - value)))
        else:
            index[dim] = 0
    return index


def first_guess(sweep_dir, pairs, backend, case, echo):
    """``pairs`` (Target, Parameter) with each parameter's start taken from the map at ``sweep_dir``.

    Raises:
        UserError: the folder has no summary, the map sweeps none of the moved
            parameters, or it measures none of the targets.
    """
    from ..sweep.summary import open_summary

    ds = open_summary(sweep_dir)
    found = {p: _coordinate(ds, p, case) for _, p in pairs if p.wave == 0}
    found = {p: c for p, c in found.items() if c is not None}
    if not found:
        raise UserError(f"--from {sweep_dir}: the map sweeps none of the parameters the targets move "
                        f"({', '.join(p.key for _, p in pairs)})")  # fmt: skip
    usable = [t for t, _ in pairs if t.wave == 0 and MAP_VARIABLES[t.quantity.name] in ds
              and not (t.quantity.name == "crest_height" and t.at_x is not None)]  # fmt: skip
    if not usable:
        raise UserError(f"--from {sweep_dir}: the map measures none of the targets (it holds wave 0's crest speed, "
                        "peak crest height, breaking place and time and breaker type)")  # fmt: skip
    dims = {dim for dim, _ in found.values()}
    sub = ds.isel(_held(ds, dims, case, backend)).transpose(*sorted(dims))
    misfit = np.zeros(sub["status"].shape)
    for t in usable:
        v = sub[MAP_VARIABLES[t.quantity.name]].values
        if t.quantity.categorical:
            misfit += np.where(v == t.value, 0.0, 1.0e6)
        else:
            misfit += np.nan_to_num(((v.astype(float) - t.value) / t.tolerance) ** 2, nan=1.0e12)
    best = np.unravel_index(int(np.argmin(misfit)), misfit.shape)
    order = sorted(dims)
    starts = {p: values[best[order.index(dim)]] for p, (dim, values) in found.items()}
    if len(dims) == 1 and len(usable) == 1 and not usable[0].quantity.categorical:
        starts = _interpolate(sub, usable[0], found, best[0]) or starts
    out = []
    for t, p in pairs:
        start = p.clip(float(starts[p])) if p in starts else p.start
        out.append((t, dataclasses.replace(p, start=start)))
    echo(f"first guess from {sweep_dir}: " + ", ".join(f"{p.key} = {p.start:.4g} {p.units}" for _, p in out))
    return out


def _interpolate(sub, target, found, k):
    """Linear interpolation of the guess along a single axis between cell k and the
    neighbour on the target's other side, or None where there is none."""
    (p, (_, values)), = found.items()
    v = sub[MAP_VARIABLES[target.quantity.name]].values.astype(float)
    for j in (k - 1, k + 1):
        across = 0 <= j < v.size and (v[j] - target.value) * (v[k] - target.value) < 0  # False with a NaN
        if across:
            f = (target.value - v[k]) / (v[j] - v[k])
            return {p: values[k] + f * (values[j] - values[k])}
    return None
