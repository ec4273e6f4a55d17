"""Parameter sweeps on dask.distributed (``gridwaves sweep``), see docs/sweeps.md.

- ``spec``: the sweep file, checked and expanded into members (``load_sweep``);
- ``runner``: the members as dask tasks, each in a process of its own (``run_sweep``);
- ``gpus``: the GPUs of a local cluster (``--gpus``), one pinned worker each, and the
  members too big for them;
- ``member``: that process, ``python -m gridwaves.sweep.member``;
- ``status``: a member's outcome, from its status record and its output file;
- ``summary``: the summary dataset, with the axes as dimensions;
- ``commands``: the ``gridwaves sweep`` and ``gridwaves chart`` command functions.
"""

from .runner import run_sweep
from .spec import load_sweep

__all__ = ["load_sweep", "run_sweep"]
