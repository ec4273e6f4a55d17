"""Analysis of gridwaves output files, on xarray objects.

Functions take the Dataset of one output file (``xr.open_dataset(path)``) and return
DataArrays along its time, each with a ``t`` coordinate in seconds:

- ``crest_path``, ``crest_height``, ``celerity``: a wave of the case, tracked along its
  direction of travel from where the case says it starts;
- ``breaking_onset``: the first frame with overturned columns (surface_crossings >= 3
  over water on the floor), as a ``BreakingOnset``;
- ``dam_break_front``: the surge front along the floor;
- ``measure_response``: what one wave did (crest speed and height, where and when it
  broke, its breaker type), as a ``WaveResponse``;
- ``spectrum``: the Welch spectrum of eta at a gauge, with Hs, Tp and the mean periods;
- ``series_of``, ``open_merged``: the gauges and probes (the file's group ``series``),
  alone or merged with the frames;
- ``rms_difference``, ``max_abs_difference``, ``at_times``, ``regrid_to_coarser``: two
  files against each other;
- ``compare_files``: everything above for two runs of one case, with figures
  (``gridwaves compare``).

Importing this package registers the accessor ``ds.gridwaves`` with the common ones
(``ds.gridwaves.crest_path()``, ``.celerity()``, ``.breaking_onset()``,
``.dam_break_front()``, ``.response()``, ``.case``). Variable names come from ``gridwaves.output.names``.
"""

from . import accessor as _accessor  # noqa: F401  (registers ds.gridwaves)
from .compare import case_differences, compare_files
from .crest import celerity, crest_height, crest_path
from .dataset import (
    along_wave,
    case_of,
    open_merged,
    open_output,
    particle_frame,
    seconds,
    series_of,
    wave_of,
    with_seconds,
)
from .differences import at_times, common_times, max_abs_difference, regrid_to_coarser, rms_difference
from .events import BreakingOnset, breaking_onset, dam_break_front, floor_wet
from .response import BREAKER_TYPES, WaveResponse, measure_response
from .spectra import gauge_record, spectrum

__all__ = [
    "BREAKER_TYPES", "BreakingOnset", "WaveResponse", "along_wave", "at_times", "breaking_onset", "case_differences",
    "case_of", "celerity",
    "common_times", "compare_files", "crest_height", "crest_path", "dam_break_front", "floor_wet",
    "gauge_record", "max_abs_difference", "measure_response", "open_merged", "open_output", "particle_frame",
    "regrid_to_coarser", "rms_difference", "seconds", "series_of", "spectrum", "wave_of", "with_seconds",
]  # fmt: skip
