"""``ds.gridwaves``: the common analyses as methods of an output file's Dataset.

    import xarray as xr
    import gridwaves.analysis  # registers the accessor

    ds = xr.open_dataset("plunging_2d_grid.nc")
    ds.gridwaves.case.spec.wave[0].height    # the resolved case the file was written from
    ds.gridwaves.crest_path("plunger").plot(x="t")
    ds.gridwaves.celerity().item()           # m/s
    ds.gridwaves.breaking_onset()            # BreakingOnset(time=..., x=..., y=..., columns=...)
    ds.gridwaves.response().breaker_type     # "plunging", "spilling", "surging" or "none"
    ds.gridwaves.spectrum("gauge0").Hs.item()  # m, from the Welch spectrum at a gauge
"""

from __future__ import annotations

from functools import cached_property

import xarray as xr

from ..waves import load_waves
from . import crest, dataset, events, response, spectra


@xr.register_dataset_accessor("gridwaves")
class GridwavesAccessor:
    """Analyses of one gridwaves output file; each method is the function of the same
    name in ``gridwaves.analysis`` applied to this Dataset."""

    def __init__(self, ds):
        self._ds = ds

    @cached_property
    def case(self):
        """The resolved ``Case`` stored in the file."""
        return dataset.case_of(self._ds)

    @property
    def waves(self):
        """The case's waves, resolved (``gridwaves.waves.Wave``)."""
        return load_waves(self.case)

    @property
    def seconds(self):
        """Simulated time of each frame (s), as a NumPy array."""
        return dataset.seconds(self._ds)

    def crest_path(self, wave=0, **kwargs):
        """See ``gridwaves.analysis.crest_path``."""
        return crest.crest_path(self._ds, wave, **kwargs)

    def crest_height(self, wave=0, **kwargs):
        """See ``gridwaves.analysis.crest_height``."""
        return crest.crest_height(self._ds, wave, **kwargs)

    def celerity(self, wave=0, **kwargs):
        """See ``gridwaves.analysis.celerity``."""
        return crest.celerity(self._ds, wave, **kwargs)

    def breaking_onset(self, **kwargs):
        """See ``gridwaves.analysis.breaking_onset``."""
        return events.breaking_onset(self._ds, **kwargs)

    def response(self, wave=0, at_x=None):
        """See ``gridwaves.analysis.measure_response``."""
        return response.measure_response(self._ds, wave, at_x)

    def dam_break_front(self, **kwargs):
        """See ``gridwaves.analysis.dam_break_front``."""
        return events.dam_break_front(self._ds, **kwargs)

    def along_wave(self, variable="eta", wave=0):
        """A surface variable along the line a wave travels on; see ``gridwaves.analysis.along_wave``."""
        return dataset.along_wave(self._ds[variable], dataset.wave_of(self._ds, wave))

    def particles(self, frame):
        """The particles of one frame; see ``gridwaves.analysis.particle_frame``."""
        return dataset.particle_frame(self._ds, frame)

    def series(self):
        """The gauges and probes, sampled every step; see ``gridwaves.analysis.series_of``."""
        return dataset.series_of(self._ds)

    def spectrum(self, gauge=0, **kwargs):
        """Welch spectrum of eta at a gauge with Hs, Tp, Tm01, Tm02; see ``gridwaves.analysis.spectrum``."""
        return spectra.spectrum(self._ds, gauge, **kwargs)
