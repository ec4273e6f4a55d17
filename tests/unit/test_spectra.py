"""``ds.gridwaves.spectrum``: Welch spectra at a gauge recover the sea state of a synthetic record
of known spectrum, written through the real time loop and writer."""

import numpy as np
import pytest
import xarray as xr
from scipy.integrate import trapezoid

import gridwaves.analysis
from gridwaves.errors import UserError
from gridwaves.synthetic import write_run
from tests.conftest import case_with

HS, TP, GAMMA = 0.08, 2.0, 3.3  # m, s, JONSWAP peak enhancement
BAND = (0.2, 2.0)  # Hz: the synthetic sea's frequencies
DURATION = 600.0  # s


def jonswap_shape(f):
    """JONSWAP variance density up to a constant factor (Hasselmann et al. 1973)."""
    fp = 1.0 / TP
    sigma = np.where(f <= fp, 0.07, 0.09)
    return f**-5.0 * np.exp(-1.25 * (fp / f) ** 4) * GAMMA ** np.exp(-((f - fp) ** 2) / (2 * sigma**2 * fp**2))


def band_moments():
    """m0, m1 of the spectrum scaled to HS over the band, by fine quadrature."""
    f = np.linspace(*BAND, 200_001)
    shape = jonswap_shape(f)
    scale = (HS / 4.0) ** 2 / trapezoid(shape, f)
    s = scale * shape
    return trapezoid(s, f), trapezoid(f * s, f), scale


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    """A gauge record of 600 s of a random-phase JONSWAP sea, every 0.05 s step."""
    _, _, scale = band_moments()
    df = 1.0 / DURATION  # harmonics of the record length
    f = np.arange(BAND[0], BAND[1] + df / 2, df)
    amplitude = np.sqrt(2.0 * scale * jonswap_shape(f) * df)
    phase = np.random.default_rng(7).uniform(0.0, 2.0 * np.pi, f.size)

    def indicator(t, x, y, z):  # the sea is uniform in x: every gauge sees the same record
        eta = np.sum(amplitude * np.cos(2.0 * np.pi * f * t + phase))
        return z - 0.2 - eta + 0.0 * x

    case = case_with("plunging_2d.toml", "domain.cell_size=0.1", f"time.duration={DURATION}", "time.max_dt=0.05",
                     "output.interval=100.0", 'output.fields=["eta"]', "output.gauges=[[1.0], [3.0]]", "wave=[]")  # fmt: skip
    path = write_run(tmp_path_factory.mktemp("spectra") / "sea.nc", case, indicator)
    return xr.open_dataset(path)


def test_sea_state_within_two_percent(record):
    m0, m1, _ = band_moments()
    sp = record.gridwaves.spectrum("gauge1")
    assert float(sp.Hs) == pytest.approx(4.0 * np.sqrt(m0), rel=0.02)
    assert float(sp.Tp) == pytest.approx(TP, rel=0.02)
    assert float(sp.Tm01) == pytest.approx(m0 / m1, rel=0.02)
    assert sp.density.attrs["units"] == "m2 Hz-1" and sp.sample_rate == pytest.approx(20.0)
    # Parseval: the spectrum's variance is the record's
    _, eta = gridwaves.analysis.gauge_record(record, 1)
    assert float(sp.m0) == pytest.approx(np.var(eta), rel=0.02)


def test_bad_gauges_are_user_errors(record):
    with pytest.raises(UserError, match="no gauge named 'gauge7'; the file has gauge0, gauge1"):
        record.gridwaves.spectrum("gauge7")
    with pytest.raises(UserError, match="gauges 0 to 1"):
        record.gridwaves.spectrum(2)
    with pytest.raises(UserError, match="a spectrum needs at least 64"):
        record.gridwaves.spectrum(0, start=DURATION - 1.0)
