"""The paper's scenes at CPU size: what each should show, measured on its output file.

Every test takes a backend name. The 2D scenes run at 2 cm (10 cells per depth; SPH at
its default spacing, half a cell, the coarsest at which its plunger still overturns;
the opposite waves, which do not break, at 1.5 cm spacing), the 3D ones at 5 to 8 cm on
a shortened tank where the scene allows it; docs/scenes.md lists what shows at which
size. SPH runs the plunger (2 s, about 140 s on one CPU core), the opposite waves
(about 50 s), the overtaking (at 5 cm, about 45 s) and the blocks here; its swell
passes too (130 s) but stays out of CI's time.
"""

import math

import numpy as np
import pytest
from scipy.signal import find_peaks

import gridwaves.analysis  # noqa: F401  (registers ds.gridwaves)
from gridwaves.analysis import breaking_onset, seconds
from gridwaves.waves import load_waves
from tests.conftest import case_with, run_to_file

BACKENDS = ["grid"]
BOTH = ["grid", "sph"]
CPU_2D = "domain.cell_size=0.02"


def run_scene(name, backend, device, tmp_path, *overrides):
    case = case_with(name, *overrides)
    ds, _ = run_to_file(case, backend, tmp_path / f"{case.name}_{backend}.nc", device)
    return ds.load(), case


def wet_overturned(ds):
    """(time, x) booleans of the 2D file: water on the floor and 3 or more surface crossings."""
    crossings = ds.surface_crossings.isel(y=0).values
    return (crossings >= 3) & (crossings % 2 == 1)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_swell_crest_never_overturns(backend, cpu, tmp_path):
    ds, case = run_scene("swell_2d.toml", backend, cpu, tmp_path, CPU_2D)
    (wave,) = load_waves(case)
    crest = ds.gridwaves.crest_path(0).values
    t = seconds(ds)
    x = ds.x.values
    # the swell is followed from shoaling to the wall, which it reaches near t = 3 s
    found = np.isfinite(crest) & (t > 0.5) & (t < 2.8)
    assert found.sum() >= 0.9 * np.count_nonzero((t > 0.5) & (t < 2.8))
    assert np.nanmax(crest) > 4.0
    # no overturned column under the crest: within 2 / A of it, where a swell would break
    near = np.abs(x[None, :] - crest[:, None]) <= 2.0 / wave.shape_factor
    assert not np.any(wet_overturned(ds) & near), "the swell overturned at its crest"


@pytest.mark.parametrize("backend", BOTH)
def test_the_plunging_breaker_overturns_just_past_its_breaking_point(backend, cpu, tmp_path):
    # 2 of the case's 3 s: the first 2 s of a 3 s run are the same steps, so the onset
    # (1.3 s at 2.59 m on the grid, 1.4 s at 2.65 m on SPH) is the same, and its lip has
    # run past the window's far end (x = 3.4 m at 2 s; 17 and 10 column-frames by then).
    # An onset after 2 s now fails. SPH at 1 cm spacing: 150 s of CPU instead of 234 s.
    ds, case = run_scene("plunging_2d.toml", backend, cpu, tmp_path, CPU_2D, "time.duration=2.0")
    (wave,) = load_waves(case)
    onset = breaking_onset(ds)
    assert onset is not None, "the surface never overturned"
    d = wave.depth
    # the vertical force ends at x_break; the crest overturns within a few depths after it
    assert wave.x_break - 0.5 * d <= onset.x <= wave.x_break + 3.0 * d, onset
    assert onset.time >= wave.breaking_time(), onset
    overturned = wet_overturned(ds)
    assert overturned.sum() >= 3  # not a single drop: the crest keeps overturning as it runs


def follow(ds, start_time, start_x, speed, end_time, half=0.25, floor=0.01):
    """A crest followed from (start_time, start_x) at its own ``speed`` (m/s): in each frame,
    the highest eta within ``half`` (m) of the last crest advanced by ``speed``.

    Returns:
        (time, x) of the frames where the highest eta there is above ``floor`` (m).
    """
    t = seconds(ds)
    x = ds.x.values
    eta = ds.eta.isel(y=0).values
    out, pos, last = [], start_x, start_time
    for k in np.nonzero((t >= start_time) & (t <= end_time))[0]:
        guess = pos + speed * (t[k] - last)
        window = np.abs(x - guess) <= half
        j = np.nanargmax(np.where(window, eta[k], -np.inf))
        if eta[k, j] > floor:
            pos, last = x[j], t[k]
            out.append((t[k], x[j]))
    return np.array(out)


@pytest.mark.parametrize("backend", BOTH)
def test_opposite_waves_cross_and_move_apart_at_their_own_speeds(backend, cpu, tmp_path):
    # SPH at 1.5 cm spacing (5.2k particles; 50 s of CPU against 240 s at 1 cm): no crest
    # breaks here, and at this spacing it reads as the grid does: +1.32 and -1.36 m/s
    # before, meeting at t = 1.9 s, x = 2.97 m, peak 0.117 m (0.063 before); after, within
    # 2 % and 18 % of those speeds, 1.4 m and then 2.5 m apart
    spacing = {"grid": [], "sph": ["sph.spacing=0.015"]}[backend]
    ds, case = run_scene("opposite_2d.toml", backend, cpu, tmp_path, CPU_2D, *spacing)
    left, right = (ds.gridwaves.crest_path(i).values for i in (0, 1))
    t = seconds(ds)
    approach = (t > 0.5) & (t < 1.3)
    c_left = float(ds.gridwaves.celerity(0, start=0.5, end=1.3))
    c_right = float(ds.gridwaves.celerity(1, start=0.5, end=1.3))
    assert c_left > 0.5 and c_right < -0.5 and np.all(left[approach] < right[approach])
    # they meet: the tallest eta of the run stands between where they were
    eta = ds.eta.isel(y=0).values
    k_meet = int(np.nanargmax(np.nanmax(eta, axis=1)))
    x_meet = float(ds.x.values[np.nanargmax(eta[k_meet])])
    assert np.nanmax(eta[k_meet]) > np.nanmax(eta[approach])
    assert 2.0 < x_meet < 4.0 and t[k_meet] > 1.3
    # after the meeting each crest runs on from there at its own speed, the left one to +x
    # and the right one to -x (low: see the case's header). Half a second on, the crests
    # are a crest width (2 / A, about 0.4 m) clear of each other; each is picked up near
    # where its own speed has taken it and followed for half a second more.
    start = t[k_meet] + 0.5
    k = int(np.searchsorted(t, start - 1e-9))
    tracks = []
    for c in (c_left, c_right):
        near = np.abs(ds.x.values - (x_meet + c * (t[k] - t[k_meet]))) <= 0.3
        x0 = ds.x.values[near][np.nanargmax(eta[k][near])]
        tracks.append(follow(ds, t[k], x0, c, t[k] + 0.5))
    a, b = tracks
    assert len(a) >= 8 and len(b) >= 8, (len(a), len(b))
    speed_l = np.polyfit(a[:, 0], a[:, 1], 1)[0]
    speed_r = np.polyfit(b[:, 0], b[:, 1], 1)[0]
    assert abs(speed_l / c_left - 1.0) < 0.35, (speed_l, c_left)
    assert abs(speed_r / c_right - 1.0) < 0.35, (speed_r, c_right)
    assert a[-1, 1] - b[-1, 1] > a[0, 1] - b[0, 1] + 0.5  # more than half a metre further apart


def held_crests(ds, waves, behind=0.6, ahead=0.15, floor=0.015, prominence=0.01):
    """The crest each wave of a 2D file holds, per frame: the highest maximum of eta
    within ``behind`` (m, a crest width) behind its forcing crest and ``ahead`` (m) in
    front of it (a held hump lags its force), above ``floor`` (m) and ``prominence`` (m)
    above the troughs on either side (scipy's find_peaks).

    Returns:
        (time, wave) arrays of the crests' x and eta (m); NaN where a wave holds none.
        Two waves holding the same crest have the same x.
    """
    t = seconds(ds)
    x = ds.x.values
    eta = ds.eta.isel(y=0).values
    where = np.full((t.size, len(waves)), np.nan)
    height = np.full_like(where, np.nan)
    for k, tk in enumerate(t):
        peaks, props = find_peaks(np.nan_to_num(eta[k], nan=-1.0), height=floor, prominence=prominence)
        for i, w in enumerate(waves):
            s = x[peaks] - float(w.crest_position(tk))
            mine = np.nonzero((s >= -behind) & (s <= ahead))[0]
            if mine.size:
                j = mine[np.argmax(props["peak_heights"][mine])]
                where[k, i], height[k, i] = x[peaks[j]], props["peak_heights"][j]
    return where, height


@pytest.mark.parametrize("backend", BOTH)
def test_the_small_fast_wave_overtakes_merges_with_and_separates_from_the_high_slow_one(backend, cpu, tmp_path):
    # SPH at 5 cm cells (2.5 cm spacing, about 4k particles) keeps its CPU time under a minute
    cell = {"grid": 0.02, "sph": 0.05}[backend]
    ds, case = run_scene("overtaking_2d.toml", backend, cpu, tmp_path, f"domain.cell_size={cell}")
    waves = slow, fast = load_waves(case)
    t = seconds(ds)
    (x_slow, x_fast), (h_slow, h_fast) = (a.T for a in held_crests(ds, waves))
    found = np.isfinite(x_slow) & np.isfinite(x_fast)
    one = np.nonzero(found & (x_slow == x_fast))[0]
    assert one.size >= 3, "the two waves never made a single crest"
    # two crests, the small fast one behind; then one; then two, the fast one in front
    before = np.nonzero(found & (x_fast < x_slow) & (t < t[one[0]]))[0]
    after = np.nonzero(found & (x_fast > x_slow) & (t > t[one[-1]]))[0]
    assert before.size >= 6 and after.size >= 6, (before, one, after)
    assert not np.any(found & (x_fast > x_slow) & (t < t[one[0]]))  # no passing before the merging
    # the overtaking one is the smaller: its crest at least 30 % lower than the high one's
    assert np.median(h_fast[before]) <= 0.7 * np.median(h_slow[before]), (h_fast[before], h_slow[before])

    # the fast one gains on the high one while its hump builds up (behind its force),
    # and after they part each runs on at its own force's speed
    def speed(x_crest, frames):
        return np.polyfit(t[frames], x_crest[frames], 1)[0]

    assert speed(x_fast, before) > speed(x_slow, before) + 0.3, (speed(x_fast, before), speed(x_slow, before))
    for x_crest, wave in ((x_slow, slow), (x_fast, fast)):
        assert abs(speed(x_crest, after) / wave.celerity - 1.0) < 0.35, (wave.name, speed(x_crest, after))


def crest_direction(ds, t0, t1, margin):
    """Direction of travel (degrees) of a straight crest, from the eta of frames between t0 and t1 (s).

    In each frame and each row of constant y (away from the side walls by ``margin``)
    the crest is the highest eta along x, refined by a parabola. One plane
    x = a + b y + c t through the crest points of all frames gives the crest's line and
    its motion; its normal lies at atan(-b) from +x. Fitting all frames at once keeps a
    single coarse frame from setting the answer.

    Returns:
        (angle of the joint fit, angles of each frame's own line fit), in degrees.
    """
    t = seconds(ds)
    x, y = ds.x.values, ds.y.values
    rows = (y > margin) & (y < y[-1] - margin)
    points, per_frame = [], []
    for k in np.nonzero((t >= t0) & (t <= t1))[0]:
        eta = ds.eta.isel(time=k).values[rows]  # (y, x)
        j = np.nanargmax(eta, axis=1)
        j = np.clip(j, 1, x.size - 2)
        em, e0, ep = (np.take_along_axis(eta, (j + o)[:, None], 1)[:, 0] for o in (-1, 0, 1))
        offset = np.clip(0.5 * (em - ep) / np.where(em - 2 * e0 + ep < 0, em - 2 * e0 + ep, -np.inf), -0.5, 0.5)
        crest_x = x[j] + offset * (x[1] - x[0])
        per_frame.append(math.degrees(math.atan(-np.polyfit(y[rows], crest_x, 1)[0])))
        points.append(np.column_stack([np.ones(rows.sum()), y[rows], np.full(rows.sum(), t[k]), crest_x]))
    pts = np.concatenate(points)
    (_, b, _), *_ = np.linalg.lstsq(pts[:, :3], pts[:, 3], rcond=None)
    return math.degrees(math.atan(-b)), np.array(per_frame)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_oblique_crest_travels_in_its_set_direction(backend, cpu, tmp_path):
    # a 3 m x 1.2 m tank at 5 cm: 60 x 24 x 10 cells; the crest is 1.2 m long, and until
    # t = 1.1 s it is clear of the far wall
    ds, case = run_scene("oblique_3d.toml", backend, cpu, tmp_path, "domain.cell_size=0.05", "domain.length=3.0",
                         "domain.width=1.2", "domain.height=0.5", "wave.0.origin=[0.0, 0.6]", "time.duration=1.1",
                         "time.max_dt=0.01", "output.gauges=[]", "sponge=[]")  # fmt: skip
    angle, per_frame = crest_direction(ds, 0.5, 1.1, margin=0.2)
    assert per_frame.size >= 10
    assert abs(angle - case.spec.wave[0].direction) < 2.0, (angle, np.round(per_frame, 2))


def inside_blocks(case, points, inset):
    """Booleans: points (n, 3) deeper than ``inset`` (m) inside any block of the case."""
    out = np.zeros(len(points), bool)
    for box in case.spec.block:
        lo, hi = np.array(box.min) + inset, np.array(box.max) - inset
        out |= np.all((points > lo) & (points < hi), axis=1)
    return out


@pytest.mark.parametrize("backend", BOTH)
def test_no_water_enters_the_blocks(backend, cpu, tmp_path):
    # 8 cm cells (50 x 31 x 8) and 2 s: the first two waves break against the blocks; SPH
    # at 10 cm cells (5 cm spacing, 19k particles) to keep its CPU time near a minute
    cell = {"grid": 0.08, "sph": 0.1}[backend]
    ds, case = run_scene("blocks_3d.toml", backend, cpu, tmp_path, f"domain.cell_size={cell}", "time.duration=2.0",
                         "time.max_dt=0.01", "output.interval=0.1",
                         'output.fields=["eta", "h", "velocity", "particles"]')  # fmt: skip
    for k in range(ds.sizes["time"]):
        p = ds.gridwaves.particles(k)
        points = np.stack([p.particle_x.values, p.particle_y.values, p.particle_z.values], axis=1)
        assert points.shape[0] > 0
        # the grid resolves a wall to within half a cell: a particle no deeper than that
        # may belong to a cell whose centre is outside
        assert not np.any(inside_blocks(case, points, 0.5 * cell)), f"water inside a block at frame {k}"
    # and the waves do get there: the surface rises against the blocks' faces
    x, y = ds.x.values, ds.y.values
    xy = np.stack(np.meshgrid(x, y, indexing="xy"), axis=-1).reshape(-1, 2)
    around = np.zeros(len(xy), bool)
    for box in case.spec.block:
        grown = (np.abs(xy - 0.5 * (np.array(box.min[:2]) + box.max[:2])) < 0.5 * (np.array(box.max[:2]) - box.min[:2]) + cell)
        around |= np.all(grown, axis=1)
    around &= ~ds.solid_mask.values.any(axis=0).reshape(-1).astype(bool)  # columns beside the blocks
    eta = ds.eta.values.reshape(ds.sizes["time"], -1)[:, around]
    assert np.nanmax(eta) > 0.03, np.nanmax(eta)
