"""Time series sampled after every step: eta at the gauges, velocity and pressure at the
probes, and the force and moment of the water on each body (``gridwaves.loads``).

They are stored in the group ``series`` of the field file (a CF ``timeSeries``, CF 9.3.1,
orthogonal layout) along the group's own unlimited ``time``: the file's root then has
one time axis, the frames', and xgcm and cf-xarray read it as it is. The samples are
kept on the solver's device between frames (``gridwaves.output.series_rows``) and written
with each frame (``NetCDFWriter``), so a run that dies keeps every sample up to its last frame.

- ``gauge_eta(time, station)``: eta at each of the case's ``output.gauges`` (m);
- ``probe_u``, ``probe_v``, ``probe_w`` (m s-1) and, when ``pressure`` is an output
  field, ``probe_pressure`` (Pa) along (``time``, ``probe``) at ``output.probes``;
- ``force_x`` ... ``force_z`` (N) and ``moment_x`` ... ``moment_z`` (N m, about the body's
  centre) along (``time``, ``body``) for each block and mesh obstacle (per metre of width in 2D).

Probe values are linear (bilinear in 2D) between the cell centres around a point, over
the wet ones only (weights renormalised): a probe near the surface or a wall reads the
water beside it, a probe with no wet centre around it reads NaN (dry). The solvers keep
the pressure as an integral over the frame's steps, so a probe's pressure after a step
is the difference of that integral since the previous sample: the pressure of the step.
"""

from __future__ import annotations

import numpy as np

from ..loads import body_names
from . import names as N

# name: (standard name, units)
PROBE_MEANING = {"probe_u": ("sea_water_x_velocity", "m s-1"), "probe_v": ("sea_water_y_velocity", "m s-1"),
                 "probe_w": ("upward_sea_water_velocity", "m s-1"),
                 N.PROBE_PRESSURE: ("sea_water_pressure_due_to_sea_water", "Pa")}  # fmt: skip
# times within this of one another (s) are one instant: the clock of a sample and of a frame start
SAME_INSTANT = 1e-9


def sample_at(field, points, cell, dimensions):
    """A cell-centre field (nx, ny, nz), NaN off water, at points (n, 3) in m: (n,) values.

    The probes' sampling on the host, for a field read in a callback or a script (the
    series themselves are sampled on the device, ``series_rows``). Linear between the 2^dim centres around each point, over the finite ones only.
    """
    field = np.asarray(field, dtype=float)
    shape = np.array(field.shape)
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    pos = pts / cell - 0.5  # in cell-centre index units
    axes = (0, 2) if dimensions == 2 else (0, 1, 2)
    base = np.floor(pos).astype(int)
    frac = pos - base
    total = np.zeros(len(pts))
    weight = np.zeros(len(pts))
    for corner in range(2 ** len(axes)):
        idx = base.copy()
        w = np.ones(len(pts))
        for bit, a in enumerate(axes):
            up = (corner >> bit) & 1
            idx[:, a] += up
            w *= frac[:, a] if up else 1.0 - frac[:, a]
        if dimensions == 2:
            idx[:, 1] = 0
        inside = np.all((idx >= 0) & (idx < shape), axis=1)
        value = np.full(len(pts), np.nan)
        value[inside] = field[idx[inside, 0], idx[inside, 1], idx[inside, 2]]
        wet = np.isfinite(value) & (w > 0)
        total[wet] += w[wet] * value[wet]
        weight[wet] += w[wet]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(weight > 0, total / np.where(weight > 0, weight, 1.0), np.nan)


def probe_points(case):
    """The case's probes as (n, 3) points (m); y = 0 in 2D."""
    probes = np.array(case.spec.output.probes, dtype=float).reshape(len(case.spec.output.probes), -1)
    if case.spec.domain.dimensions == 2:
        return np.stack([probes[:, 0], np.zeros(len(probes)), probes[:, 1]], axis=1)
    return probes


def series_variables(case):
    """Names of the series variables a run of ``case`` writes (empty: no series group)."""
    out = case.spec.output
    names = [N.GAUGE_ETA] if out.gauges else []
    if out.probes:
        names += list(N.PROBE_VELOCITY) + ([N.PROBE_PRESSURE] if "pressure" in out.fields else [])
    if body_names(case):
        names += list(N.FORCE) + list(N.MOMENT)
    return names


class StepPressure:
    """The pressure of each step from the solver's frame mean (``sim.pressure()``).

    The solvers keep a frame's pressure as its integral over the frame's steps; the
    integral (mean times time since the frame began) less its value at the previous
    call, over the time between, is the pressure of the steps since that call. Call it
    after every step, in order, with the mean, as a field or sampled at points.
    """

    def __init__(self):
        self._last = (None, None)  # (time, integral since the frame's start) of the previous call

    def __call__(self, time, frame_started, mean):
        """The step pressure at ``time`` (s) from the ``mean`` since ``frame_started`` (s)."""
        mean = np.asarray(mean, dtype=float)
        start = frame_started
        elapsed = time - start
        if elapsed <= SAME_INSTANT:  # no step since the frame began: the solver's own pressure now
            self._last = (time, np.zeros_like(mean))
            return mean
        integral = mean * elapsed
        before, previous = self._last
        # the previous call counts only when it lies inside this frame's steps (not before
        # the frame began, nor after now: a retry went back)
        if before is None or not start + SAME_INSTANT < before < time - SAME_INSTANT:
            before, previous = start, np.zeros_like(mean)
        self._last = (time, integral)
        # a place that was dry at the previous call had no integral there
        return (integral - np.nan_to_num(previous)) / (time - before)
