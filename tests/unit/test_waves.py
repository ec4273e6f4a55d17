"""The wave force model: properties a reader of the seed paper would recognise, and the
agreement of its Warp function with the NumPy twin."""

import math

import numpy as np
import pytest

from gridwaves.waves import NO_BREAK, Wave, evaluate
from gridwaves.waves.forcing import evaluate_on_device

G = 9.81
PAPER = dict(height=0.24, depth=0.2, celerity=2.0, lambda_x=1.0, lambda_z=32.5, x_shoal=0.5, x_break=3.0)


def surface_az(wave, x, t, level=0.2):
    z = np.full_like(x, level)
    return evaluate([wave], x, 0.0, z, z, t)[2]


def test_vertical_force_peaks_at_the_moving_crest():
    w = Wave(**PAPER, start_time=0.2)
    x = np.linspace(0.0, 6.0, 60001)
    for t in (0.3, 0.7, 1.1):
        az = surface_az(w, x, t)
        expected = 0.5 + 2.0 * (t - 0.2)
        assert x[np.argmax(az)] == pytest.approx(expected, abs=2e-4)
        assert az.max() == pytest.approx(0.24 * 32.5, rel=1e-9)


def test_vertical_force_is_zero_at_and_beyond_the_breaking_point():
    w = Wave(**PAPER)
    x = np.linspace(0.0, 6.0, 6001)
    for t in (0.5, 1.2, 1.5, 2.0):
        az = surface_az(w, x, t)
        assert np.all(az[x >= 3.0] == 0.0)
    # just before the breaking point the crest still pushes up
    assert surface_az(w, np.array([2.999]), 1.25)[0] > 7.0


def test_no_force_before_the_start_time():
    w = Wave(**PAPER, start_time=1.0)
    x = np.linspace(0, 6, 101)
    z = np.full_like(x, 0.3)
    for comp in evaluate([w], x, 0.0, z, 0.2, 0.999):
        assert np.all(comp == 0.0)


def test_horizontal_force_peak_position_value_and_antisymmetry():
    w = Wave(**PAPER)
    a = w.shape_factor
    dz = np.linspace(-0.6, 0.6, 120001)
    ax = evaluate([w], 1.0, 0.0, 0.2 + dz, 0.2, 0.5)[0]
    peak = np.argmax(ax)
    assert a * dz[peak] == pytest.approx(math.asinh(1.0), abs=1e-3)
    assert ax[peak] == pytest.approx(0.5 * math.sqrt(G * 0.2) * 1.0, rel=1e-6)
    # lifted water is pushed forward, lowered water pulled back (the backflow)
    np.testing.assert_allclose(ax, -ax[::-1], atol=1e-12)
    assert np.all(ax[dz > 0] > 0) and np.all(ax[dz < 0] < 0)


def half_max_width(wave):
    dz = np.linspace(0.0, 5.0, 200001)
    ax = evaluate([wave], 1.0, 0.0, dz, 0.0, 0.5)[0]
    above = dz[ax >= 0.5 * ax.max()]
    return above.max() - above.min()


def test_horizontal_profile_widens_as_height_falls():
    widths = [half_max_width(Wave(**{**PAPER, "height": h})) for h in (0.32, 0.08, 0.02)]
    # A ~ sqrt(H): a quarter of the height doubles the width in dz
    assert widths[1] / widths[0] == pytest.approx(2.0, rel=1e-3)
    assert widths[2] / widths[1] == pytest.approx(2.0, rel=1e-3)


def test_rotating_a_wave_rotates_its_field():
    rng = np.random.default_rng(3)
    n = 2000
    x, y = rng.uniform(-3, 3, n), rng.uniform(-3, 3, n)
    z, z0 = rng.uniform(0.0, 0.45, n), rng.uniform(0.05, 0.35, n)
    theta = 30.0
    base = Wave(**PAPER, origin=(0.0, 0.0))
    turned = Wave(**PAPER, origin=(0.0, 0.0), direction=theta)
    c, s = math.cos(math.radians(theta)), math.sin(math.radians(theta))
    # the rotated wave seen at rotated points equals the original wave, its vector rotated
    ax0, ay0, az0 = evaluate([base], x, y, z, z0, 0.9)
    ax1, ay1, az1 = evaluate([turned], c * x - s * y, s * x + c * y, z, z0, 0.9)
    np.testing.assert_allclose(ax1, c * ax0 - s * ay0, atol=1e-12)
    np.testing.assert_allclose(ay1, s * ax0 + c * ay0, atol=1e-12)
    np.testing.assert_allclose(az1, az0, atol=1e-12)


def test_time_curves_scale_their_parameter_exactly():
    t = 0.8
    plain = Wave(**PAPER)
    half_lz = Wave(**PAPER, curves={"lambda_z": ((0.0, 1.0), (0.4, 0.5))})
    x = np.linspace(0, 6, 3001)
    np.testing.assert_allclose(surface_az(half_lz, x, t), 0.5 * surface_az(plain, x, t), rtol=1e-12)
    lx = Wave(**PAPER, curves={"lambda_x": ((0.0, 0.0), (1.6, 1.0))})  # factor 0.5 at tau = 0.8
    dz = np.linspace(-0.3, 0.3, 61)
    np.testing.assert_allclose(
        evaluate([lx], 1.0, 0.0, 0.2 + dz, 0.2, t)[0], 0.5 * evaluate([plain], 1.0, 0.0, 0.2 + dz, 0.2, t)[0], rtol=1e-12
    )
    # a height curve scales H itself: at the crest a_z = f H lambda_z
    rising = Wave(**PAPER, curves={"height": ((0.0, 0.0), (1.0, 1.0))})
    crest = float(rising.crest_position(t))
    assert surface_az(rising, np.array([crest]), t)[0] == pytest.approx(0.8 * 0.24 * 32.5, rel=1e-12)


def test_celerity_curve_moves_the_crest_by_its_integral():
    w = Wave(**PAPER, curves={"celerity": ((0.0, 0.0), (1.0, 1.0))})  # accelerating from rest
    x = np.linspace(0.0, 6.0, 60001)
    for t in (0.5, 1.0, 1.5):
        travelled = 0.5 * t * t if t <= 1.0 else 0.5 + (t - 1.0)
        assert x[np.argmax(surface_az(w, x, t))] == pytest.approx(0.5 + 2.0 * travelled, abs=2e-4)


def test_crest_profile_maps_onto_height_along_the_crest():
    prof = ((-1.0, 0.25), (1.0, 1.0))
    w = Wave(**PAPER, crest_profile=prof)
    t = 0.6
    crest = float(w.crest_position(t))
    ys = np.array([-1.0, 0.0, 1.0])
    z = np.full(3, 0.2)
    az = evaluate([w], np.full(3, crest), ys, z, z, t)[2]
    np.testing.assert_allclose(az, np.array([0.25, 0.625, 1.0]) * 0.24 * 32.5, rtol=1e-12)


def test_limited_crest_width():
    w = Wave(**PAPER, crest_width=2.0, crest_edge=0.25, origin=(0.0, 1.5))
    t = 0.6
    crest = float(w.crest_position(t))
    ys = np.array([1.5, 2.25, 2.5, 2.6, 0.4])
    z = np.full(ys.shape, 0.2)
    az = evaluate([w], np.full(ys.shape, crest), ys, z, z, t)[2]
    assert az[0] == pytest.approx(0.24 * 32.5) and az[1] == pytest.approx(0.24 * 32.5)
    assert az[2] == 0.0 and az[3] == 0.0 and az[4] == 0.0
    mid = evaluate([w], crest, 2.375, 0.2, 0.2, t)[2]
    assert mid == pytest.approx(0.5 * 0.24 * 32.5, rel=1e-9)  # half way down the taper


def test_opposite_waves_keep_their_sign_when_combined():
    left = Wave(height=0.27, depth=0.25, celerity=2.0, lambda_x=1.0, x_shoal=0.5)
    right = Wave(height=0.23, depth=0.25, celerity=-2.0, lambda_x=-1.0, x_shoal=5.5, x_break=-NO_BREAK)
    t = 0.5
    dz = 0.15
    x = np.linspace(0.0, 6.0, 601)
    ax = evaluate([left, right], x, 0.0, 0.25 + dz, 0.25, t)[0]
    ax_right = evaluate([right], x, 0.0, 0.25 + dz, 0.25, t)[0]
    assert np.all(ax_right < 0)
    # |a_x| of the lower right wave is smaller everywhere here, so the left one wins ...
    assert np.all(ax > 0)
    # ... but alone against a weaker left wave the right one keeps its negative push
    weak_left = Wave(height=0.27, depth=0.25, celerity=2.0, lambda_x=0.3, x_shoal=0.5)
    ax2 = evaluate([weak_left, right], x, 0.0, 0.25 + dz, 0.25, t)[0]
    assert np.all(ax2 < 0)
    # the right wave's crest moves left and breaks past its x_break in its own direction
    br = Wave(height=0.23, depth=0.25, celerity=-2.0, lambda_x=-1.0, x_shoal=5.5, x_break=4.0)
    az = surface_az(br, x, 0.6, level=0.25)
    assert np.all(az[x <= 4.0] == 0.0) and az[np.argmin(np.abs(x - 4.3))] > 7.0


def test_overtaking_pair_takes_the_larger_force_per_component():
    slow = Wave(height=0.27, depth=0.25, celerity=2.0, x_shoal=1.0)
    fast = Wave(height=0.23, depth=0.25, celerity=3.0, x_shoal=0.0)
    x = np.linspace(0, 6, 2001)
    t = 0.8
    both = surface_az(slow, x, t, 0.25), surface_az(fast, x, t, 0.25)
    combined = evaluate([slow, fast], x, 0.0, np.full_like(x, 0.25), 0.25, t)[2]
    np.testing.assert_allclose(combined, np.maximum(*both), rtol=0, atol=0)


WAVE_SETS = {
    "paper": [Wave(**PAPER)],
    "curves": [Wave(**PAPER, start_time=0.2, curves={"height": ((0, 0), (0.3, 1.0)), "celerity": ((0, 0.5), (1.0, 1.5)),
                                                       "lambda_z": ((0.0, 1.0), (0.5, 0.3), (1.0, 1.2))})],
    "oblique": [Wave(**PAPER, direction=15.0, origin=(0.5, -0.3), crest_profile=((-2, 0.5), (0, 1.0), (2.0, 0.7)))],
    "limited": [Wave(**PAPER, direction=-60.0, crest_width=1.5, crest_edge=0.3, origin=(2.0, 1.0))],
    "crossing": [
        Wave(height=0.27, depth=0.25, celerity=2.0, x_shoal=0.5, x_break=4.0),
        Wave(height=0.23, depth=0.25, celerity=-2.0, lambda_x=-1.0, x_shoal=5.5, x_break=1.0),
        Wave(height=0.26, depth=0.25, celerity=2.0, direction=45.0, x_shoal=0.2),
    ],
}


@pytest.mark.parametrize("name", sorted(WAVE_SETS))
def test_warp_function_matches_numpy_twin(name):
    waves = WAVE_SETS[name]
    rng = np.random.default_rng(7)
    n = 20000
    x, y = rng.uniform(0, 6, n), rng.uniform(-1, 3, n)
    z, z0 = rng.uniform(0.0, 0.6, n), rng.uniform(0.0, 0.4, n)
    scale = max(max(w.peak_az, w.peak_ax) for w in waves)
    for t in (0.0, 0.35, 0.9, 1.7):
        ref = evaluate(waves, x, y, z, z0, t)
        dev = evaluate_on_device(waves, x, y, z, z0, t, device="cpu")
        for k in range(3):
            # float32 against float64: a few units of float32 precision of the peak value
            np.testing.assert_allclose(dev[k], ref[k], rtol=0, atol=2e-6 * scale, err_msg=f"component {k}, t={t}")


def test_warp_function_with_no_waves_gives_zero():
    dev = evaluate_on_device([], np.ones(5), np.zeros(5), np.ones(5), np.zeros(5), 1.0, device="cpu")
    assert all(np.all(c == 0) for c in dev)


def test_the_device_record_of_a_wave_carries_every_parameter_by_its_name():
    from gridwaves.case import load_case
    from gridwaves.waves import load_waves
    from gridwaves.waves.forcing import PLAIN, pack_waves
    from tests.conftest import CASES

    (wave,) = load_waves(load_case(CASES / "oblique_3d.toml"))
    (record,), points = pack_waves([wave])
    assert {"height", "depth", "celerity", "lambda_x", "lambda_z", "x_shoal", "x_break", "start_time"} <= set(PLAIN)
    for name in PLAIN:
        assert getattr(record, name) == pytest.approx(getattr(wave, name), rel=1e-6), name
    first, count = record.crest_profile_first, record.crest_profile_count
    np.testing.assert_allclose(points[first : first + count], wave.crest_profile)
    first, count = record.height_first, record.height_count
    np.testing.assert_allclose(points[first : first + count], wave.curves["height"])
    assert record.depth_count == 0  # no curve: the factor is 1
