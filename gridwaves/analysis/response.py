"""What the water did with one wave: crest speed and height, breaking, breaker type.

``measure_response(ds, wave, at_x)`` reads one output file (what ``gridwaves run``
writes, or the Dataset ``Simulation.run`` returns; it needs ``eta``, which brings
``surface_crossings``) and returns a ``WaveResponse``. The measures, from the output
alone:

- **the wave's crest**, per frame: the highest eta along its line of travel over the
  stretch it has swept, from x_shoal - 2 / A to 2 / A ahead of the furthest of its
  forcing crest and of the last crest found moved on at sqrt(g (d + H)) (a free crest
  travels no faster), over columns whose bed lies below still water (not a shore),
  refined to a fraction of a cell (``highest_crest``); none where that maximum lies on
  an end of the stretch or below ``CREST_FLOOR`` H. Unlike
  ``crest_path``, which looks near the forcing crest, this finds the crest the water
  made wherever it is: a forcing faster than the water leaves a low, slow hump behind;
- **crest speed**: the least-squares slope of that crest's path over the frames before
  the breaking onset (the whole run when it never breaks or breaks before three crests
  were found); NaN with fewer than three crests;
- **crest height**: the highest crest eta above still water over the run
  (``peak_crest_height``); with ``at_x``, the crest's eta as it passes x = at_x,
  interpolated linearly between the two frames around the passage (NaN when the crest
  never gets there);
- **overturned column**: a column with water on its floor (an odd surface-crossing
  count) and 3 or more crossings: an air tube under a lip, or a drop above the water.
  Only columns near the wave count: from ``REACH_BEHIND`` / A behind its crest to
  ``REACH_AHEAD`` / A ahead of it along its line of travel (A the wave's shape factor,
  1 / A about the half-width of its hump; the crest where none was found: the last one
  moved on as the forcing moved, or before the first, the forcing crest), so that
  another wave's breaking is not this one's;
- **breaking**: the first frame with an overturned column: ``break_t`` (s, the frame's
  time; the true onset lies within one output interval before) and ``break_x`` (m, the
  mean x of those columns); both None when the wave never overturns;
- **overturned extent**: in each frame, the length along the line of travel covered by
  overturned columns (the number of distinct cells they occupy there, times the cell
  size); ``overturned_extent`` is its largest value over the run;
- **run-up**: where the bed rises above still water (a shore), the highest eta over
  such columns with water on their floor, over the run (m above still water); None when
  the case has no shore.

The breaker type, in this order:

- ``plunging``: it breaks, and the overturned extent reaches both ``PLUNGE_CELLS`` cells
  and ``PLUNGE_FRACTION`` of the peak crest height: a lip thrown ahead of the crest over
  an air tube long enough to be resolved and comparable with the wave itself;
- ``spilling``: it breaks, with a smaller overturned extent: the crest's top overturns
  over a patch small compared with the wave height (white water riding down its face);
- ``surging``: it never overturns, the case has a shore, and the water runs up it by at
  least ``RUNUP_CELLS`` cells and ``RUNUP_FRACTION`` of the peak crest height;
- ``none``: it never overturns and does not run up a shore (a swell, or a hump that
  decays).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ..errors import UserError
from ..output import names as N
from .crest import highest_crest
from .dataset import along_wave, case_of, seconds, wave_of
from .events import floor_wet

BREAKER_TYPES = ("spilling", "plunging", "surging", "none")
OVERTURNED_CROSSINGS = 3  # surface crossings of a column over a wet floor: lip, air, water below
PLUNGE_CELLS = 3  # an air tube needs a few cells to be resolved at all
PLUNGE_FRACTION = 0.5  # of the peak crest height: a lip comparable with the wave, not a patch on its top
RUNUP_CELLS = 1  # run-up thinner than a cell is not resolved
RUNUP_FRACTION = 0.2  # of the peak crest height
CREST_FLOOR = 0.02  # of the forcing's H: lower maxima are the still surface's ripples
MARGIN = 2.0  # in units of 1 / A: the stretch a crest is looked for in reaches this far past its ends
REACH_BEHIND = 2.0  # in units of 1 / A behind the crest
REACH_AHEAD = 6.0  # in units of 1 / A ahead of it: a plunging jet lands a wave height or two ahead


@dataclass(frozen=True)
class WaveResponse:
    """What one wave of a run did (module docstring: how each is measured).

    Attributes:
        wave: the wave's name in the case.
        crest_speed: crest speed up to the breaking onset (m/s); NaN with fewer than
            three crests found.
        crest_height: crest eta above still water (m): at ``at_x`` when given, else the
            peak over the run; NaN when no crest was found (or it never reached at_x).
        peak_crest_height: highest tracked crest eta over the run (m); NaN without a crest.
        at_x: the place (x, m) crest_height was read at, or None.
        break_t: time of the first frame with an overturned column near the wave (s),
            or None when it never breaks.
        break_x: mean x of those columns (m), or None.
        breaker_type: ``spilling``, ``plunging``, ``surging`` or ``none``.
        overturned_extent: largest length along the line of travel covered by
            overturned columns in one frame (m); 0 when it never breaks.
        runup: highest eta over a shore (m above still water), or None without a shore.
        cell_size: the run's cell size (m), which limits every length above.
    """

    wave: str
    crest_speed: float
    crest_height: float
    peak_crest_height: float
    at_x: float | None
    break_t: float | None
    break_x: float | None
    breaker_type: str
    overturned_extent: float
    runup: float | None
    cell_size: float

    @property
    def breaks(self):
        return self.break_t is not None

    def as_record(self):
        """The fields as a JSON-friendly dict (NaN as None)."""
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in asdict(self).items()}


def _along(ds, w):
    """Distance of every column (y, x) from the wave's origin along its direction of travel (m)."""
    theta = math.radians(w.direction)
    x = ds[N.X].values[None, :]
    y = ds[N.Y].values[:, None]
    return (x - w.origin[0]) * math.cos(theta) + (y - w.origin[1]) * math.sin(theta)


def wave_crest(ds, wave=0):
    """The wave's crest per frame (module docstring): highest eta over the stretch it has swept.

    Returns:
        (position along the line of travel (m), crest eta (m)), arrays along time, NaN
        where no crest was found.
    """
    w = wave_of(ds, wave)
    eta = ds[N.ETA]
    if N.BED in ds:  # water run up a shore stands above still water without being a crest
        eta = eta.where(ds[N.BED] < case_of(ds).spec.water.level)
    line = along_wave(eta, w)
    s = line["along"].values
    eta = line.transpose(N.TIME, "along").values
    t = seconds(ds)
    margin = MARGIN / w.shape_factor
    free = math.sqrt(w.gravity * (w.depth + w.height))
    position, height = np.full(t.shape, np.nan), np.full(t.shape, np.nan)
    last = None  # (time, position) of the last crest found
    for k, tk in enumerate(t):
        if tk < w.start_time - 1e-9:  # frame times carry the round-off of summed steps
            continue
        front = float(w.crest_position(tk))
        if last is not None:
            front = max(front, last[1] + free * (tk - last[0]))
        sel = (s >= w.x_shoal - margin) & (s <= front + margin)
        found = highest_crest(s[sel], eta[k, sel], CREST_FLOOR * w.height)
        if found is not None:
            position[k], height[k] = found
            last = (tk, position[k])
    return position, height


def _speed(t, path, end):
    """Least-squares slope of a crest path (m/s) over its frames up to ``end``; NaN with fewer than three."""
    use = np.isfinite(path) & (t <= (math.inf if end is None else end))
    if use.sum() < 3:
        return math.nan
    return float(np.polyfit(t[use], path[use], 1)[0])


def _expected_crest(path, w, t):
    """Crest position per frame: the tracked one, else the last one advanced as the forcing moved,
    else (before the first) the forcing crest itself."""
    out = np.asarray(w.crest_position(t), dtype=float).copy()
    last = None
    for k, p in enumerate(path):
        if np.isfinite(p):
            out[k] = p
            last = k
        elif last is not None:
            out[k] = path[last] + float(w.crest_position(t[k]) - w.crest_position(t[last]))
    return out


def overturned_near_crest(ds, wave=0, path=None):
    """Overturned columns near a wave's crest, per frame.

    Args:
        ds, wave: as ``measure_response``.
        path: the crest's position per frame, if known (``wave_crest``).

    Returns:
        Boolean array (time, y, x): water on the floor, ``OVERTURNED_CROSSINGS`` or more
        crossings, and within the reach of the wave's (expected) crest.
    """
    w = wave_of(ds, wave)
    crossings = ds[N.CROSSINGS].transpose(N.TIME, N.Y, N.X).values
    over = (crossings >= OVERTURNED_CROSSINGS) & floor_wet(ds).transpose(N.TIME, N.Y, N.X).values
    t = seconds(ds)
    crest = _expected_crest(wave_crest(ds, wave)[0] if path is None else path, w, t)
    offset = _along(ds, w)[None, :, :] - crest[:, None, None]
    a = w.shape_factor
    return over & (offset >= -REACH_BEHIND / a) & (offset <= REACH_AHEAD / a)


def _extent(over_frame, along, cell):
    """Length along the line of travel that one frame's overturned columns cover (m)."""
    if not over_frame.any():
        return 0.0
    return float(np.unique(np.floor(along[over_frame] / cell)).size * cell)


def _runup(ds, level):
    """Highest eta over columns whose bed is above still water (m), or None without such columns."""
    if N.BED not in ds:
        return None
    shore = ds[N.BED].transpose(N.Y, N.X).values > level
    if not shore.any():
        return None
    eta = ds[N.ETA].transpose(N.TIME, N.Y, N.X).values
    wet = floor_wet(ds).transpose(N.TIME, N.Y, N.X).values & shore[None] & np.isfinite(eta)
    return float(eta[wet].max()) if wet.any() else 0.0


def _height_at(path, height, along_x):
    """Crest height as the crest passes ``along_x``, interpolated between the frames around it."""
    for k in range(len(path) - 1):
        p0, p1 = path[k], path[k + 1]
        if np.isfinite(p0) and np.isfinite(p1) and p0 <= along_x <= p1 and p1 > p0:
            f = (along_x - p0) / (p1 - p0)
            return float(height[k] + f * (height[k + 1] - height[k]))
    return math.nan


def classify(breaks, overturned_extent, peak_height, runup, cell):
    """The breaker type from the measures (module docstring: the definitions)."""
    height = peak_height if math.isfinite(peak_height) else 0.0
    if breaks:
        plunging = overturned_extent >= PLUNGE_CELLS * cell - 1e-9 and overturned_extent >= PLUNGE_FRACTION * height
        return "plunging" if plunging else "spilling"
    if runup is not None and runup >= max(RUNUP_CELLS * cell, RUNUP_FRACTION * height):
        return "surging"
    return "none"


def measure_response(ds, wave=0, at_x=None) -> WaveResponse:
    """What one wave did in a run.

    Args:
        ds: an output file's Dataset (needs eta and surface_crossings; run-up needs the
            bed_elevation that every output file has).
        wave: index or name of the wave in the case.
        at_x: x (m) at which to read the crest height as the crest passes; None for the
            peak over the run.

    Returns:
        ``WaveResponse``.

    Raises:
        UserError: the file lacks eta, the wave does not exist, or at_x is given for a
            wave that does not travel along x.
    """
    if N.ETA not in ds or N.CROSSINGS not in ds:
        raise UserError("this file has no eta and surface_crossings: add 'eta' to output.fields of the case")
    w = wave_of(ds, wave)
    case = case_of(ds)
    cell = case.spec.domain.cell_size
    t = seconds(ds)
    path, height = wave_crest(ds, wave)
    over = overturned_near_crest(ds, wave, path)
    hits = np.nonzero(over.any(axis=(1, 2)))[0]
    break_t = break_x = None
    if hits.size:
        k = int(hits[0])
        break_t = float(t[k])
        break_x = float(np.broadcast_to(ds[N.X].values[None, :], over.shape[1:])[over[k]].mean())
    along = _along(ds, w)
    extent = max((_extent(over[k], along, cell) for k in hits), default=0.0)

    peak = float(np.nanmax(height)) if np.isfinite(height).any() else math.nan
    # the frames before the onset: from it on, a lip may carry the highest eta
    speed = _speed(t, path, None if break_t is None else break_t - 1e-6)
    if not math.isfinite(speed):
        speed = _speed(t, path, None)
    if at_x is None:
        reported = peak
    else:
        cos = math.cos(math.radians(w.direction))
        if abs(cos) < 1e-6:
            raise UserError(f"at_x = {at_x} m: wave {w.name!r} travels along y (direction {w.direction} degrees), "
                            "so it passes no single x")  # fmt: skip
        reported = _height_at(path, height, (at_x - w.origin[0]) / cos)
    runup = _runup(ds, case.spec.water.level)
    return WaveResponse(wave=w.name, crest_speed=float(speed), crest_height=reported, peak_crest_height=peak,
                        at_x=None if at_x is None else float(at_x), break_t=break_t, break_x=break_x,
                        breaker_type=classify(break_t is not None, extent, peak, runup, cell),
                        overturned_extent=extent, runup=runup, cell_size=cell)  # fmt: skip
