"""Wave spectra at the gauges: the variance density of eta and the sea-state parameters.

``spectrum(ds, gauge)`` resamples one gauge's record (sampled every step, so at
uneven times) onto a uniform clock and estimates its one-sided variance density
S(f) (m^2 Hz^-1) by Welch's method (``scipy.signal.welch``: Hann-windowed segments
overlapping by half, averaged). The spectral moments m_n = integral f^n S(f) df are
integrals of the whole record's periodogram, which are exact where Welch's estimate
only averages (Parseval: m0 is the record's variance):

    Hs   = 4 sqrt(m0)          significant wave height (spectral, H_m0)
    Tm01 = m0 / m1             mean period
    Tm02 = sqrt(m0 / m2)       zero-crossing period
    Tp   = 1 / f_p             peak period, f_p refined by a parabola through the
                               highest bin and its neighbours (in log S)
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from ..errors import UserError
from ..output import names as N
from .dataset import seconds, series_of


def gauge_record(ds, gauge):
    """One gauge's eta (m) and its sample times (s), NaN samples (a dry gauge) removed.

    Args:
        ds: the Dataset of an output file.
        gauge: the gauge's index in the case's output.gauges, or its name ("gauge0").
    """
    ds = series_of(ds)
    if N.GAUGE_ETA not in ds:
        raise UserError("this file has no gauges: give output.gauges in the case")
    names = [str(s) for s in ds[N.STATION_NAME].values] if N.STATION_NAME in ds else []
    if isinstance(gauge, str):
        if gauge not in names:
            raise UserError(f"no gauge named {gauge!r}; the file has {', '.join(names)}")
        gauge = names.index(gauge)
    count = ds.sizes[N.STATION]
    if not 0 <= gauge < count:
        raise UserError(f"gauge {gauge}: the file has gauges 0 to {count - 1}")
    t = seconds(ds, N.SERIES_TIME)
    eta = np.asarray(ds[N.GAUGE_ETA].isel({N.STATION: gauge}).values, dtype=float)
    keep = np.isfinite(eta) & np.isfinite(t)
    return t[keep], eta[keep]


def spectrum(ds, gauge=0, start=0.0, sample_rate=None, segment=None):
    """The variance density spectrum of eta at one gauge, with Hs, Tp, Tm01 and Tm02.

    Args:
        ds: the Dataset of an output file.
        gauge: the gauge's index in output.gauges, or its name ("gauge0").
        start: leave out the record before this time (s), e.g. the spin-up.
        sample_rate: rate of the uniform clock the record is resampled to (Hz);
            default the median rate of the steps.
        segment: length of Welch's segments (s); default an eighth of the record
            (rounded down to a power of two samples), which averages about 15 of them.
            Longer segments resolve frequency more finely, with more scatter.

    Returns:
        An ``xr.Dataset`` with ``density`` S(f) (m^2 Hz^-1) along ``frequency`` (Hz), and
        the scalars ``Hs`` (m), ``Tp``, ``Tm01``, ``Tm02`` (s) and ``m0`` (m^2).

    Raises:
        UserError: no such gauge, or too short a record for a spectrum.
    """
    from scipy.integrate import trapezoid
    from scipy.signal import periodogram, welch

    t, eta = gauge_record(ds, gauge)
    t, eta = t[t >= start], eta[t >= start]
    if len(t) < 64:
        raise UserError(f"gauge {gauge}: {len(t)} samples after t = {start} s; a spectrum needs at least 64")
    fs = float(sample_rate) if sample_rate else 1.0 / float(np.median(np.diff(t)))
    clock = np.arange(t[0], t[-1], 1.0 / fs)
    signal = np.interp(clock, t, eta)
    n = len(signal) // 8 if segment is None else round(segment * fs)
    nperseg = 2 ** int(np.log2(max(n, 16)))
    if nperseg > len(signal):
        raise UserError(f"segment {segment} s is longer than the record ({len(signal) / fs:.4g} s)")
    f, density = welch(signal, fs=fs, nperseg=nperseg, detrend="constant", scaling="density")
    # the moments from the periodogram of the whole record: it integrates to the record's
    # variance exactly (Parseval), where Welch's windowed segments weigh the wave groups
    # unevenly (a few % on m0 for a peaked sea of a few hundred waves)
    f_all, raw = periodogram(signal, fs=fs, detrend="constant", scaling="density")
    m0, m1, m2 = (trapezoid(f_all**k * raw, f_all) for k in range(3))
    peak = int(np.argmax(density))
    fp = f[peak]
    if 0 < peak < len(f) - 1 and np.all(density[peak - 1 : peak + 2] > 0):
        a, b, c = np.log(density[peak - 1 : peak + 2])
        fp += 0.5 * (a - c) / (a - 2 * b + c) * (f[1] - f[0])  # vertex of the parabola through the three bins
    return xr.Dataset(
        {
            "density": ("frequency", density, {"units": "m2 Hz-1", "long_name": "variance density of eta"}),
            "Hs": ((), 4.0 * np.sqrt(m0), {"units": "m", "long_name": "significant wave height, 4 sqrt(m0)"}),
            "Tp": ((), 1.0 / fp if fp > 0 else np.nan, {"units": "s", "long_name": "peak period"}),
            "Tm01": ((), m0 / m1 if m1 > 0 else np.nan, {"units": "s", "long_name": "mean period, m0 / m1"}),
            "Tm02": ((), np.sqrt(m0 / m2) if m2 > 0 else np.nan, {"units": "s",
                                                                    "long_name": "zero-crossing period"}),
            "m0": ((), m0, {"units": "m2", "long_name": "variance of eta"}),
        },
        coords={"frequency": ("frequency", f, {"units": "Hz"})},
        attrs={"gauge": str(gauge), "start": start, "sample_rate": fs, "segment": nperseg / fs},
    )
