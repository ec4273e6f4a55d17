"""The search's short runs: each candidate a sweep member, run here or on dask workers.

A candidate is the case with the moved parameters set (``parameters.set_parameters``),
cut short and written lighter than the case itself:

- ``time.duration``: just past what the targets need (``needed_duration``): the crest's
  passage of a crest height's place, or the forcing's breaking time for a breaking
  target and a breaker type; the case's own where a target needs the whole run (a peak
  crest height; a crest speed, which is read up to the onset, unless a breaking target
  of its wave is given too; a wave that is never cut);
- ``output``: eta alone (it brings the surface crossings that breaking is read from),
  a frame at least every ``FRAME_INTERVAL``, no gauges or probes.

Each candidate is a ``gridwaves.sweep`` member in the runs folder (``members/``: its
case, output, status record and log; ``trials.jsonl`` has a line per run the search
used: its parameters, what it gave, its device and worker), run by the member machinery
of the sweeps: in
this process (``sweep.member.run_member``) where there is one worker, else as dask tasks
(``sweep.runner.submit_member``), one process per member on its worker, pinned to its
GPU. A candidate whose run is in the folder already is not run again, so a calibration
stopped midway resumes where it was. Its measures come from
``gridwaves.analysis.response.measure_response``.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

from ..case import Case, validate_raw
from ..errors import UserError
from ..logs import LOG
from ..sweep import status as S
from ..sweep.spec import Member, member_id
from ..sweep.summary import MEMBERS_DIR, member_paths
from ..waves import load_waves
from .limits import along_wave
from .parameters import set_parameters
from .search import Trial

FRAME_INTERVAL = 0.02  # s: the most between frames of a short run (breaking is seen at frames only)
PASSAGE_MARGIN = 1.25  # on the time a crest needs to reach a place at the speed below
MARGIN_S = 0.3  # s past the moment a target needs
TRIALS_NAME = "trials.jsonl"  # a line per run the searches used, in the runs folder
BREAK_MARGIN_S = 1.0  # s past the forcing's breaking time: the overturn follows, and a plunge takes time to show


def needed_duration(case, targets):
    """How long a short run of ``case`` must last for ``targets`` (s), at most the case duration."""
    waves = load_waves(case)
    need = 0.0
    for t in targets:
        w = waves[t.wave]
        name = t.quantity.name
        if name == "crest_height":
            if t.at_x is None:
                return case.spec.time.duration  # the peak over the whole run
            along = along_wave(w, t.at_x)
            # the slower of the forcing and the long-wave speed sqrt(g d): a crest of some
            # height runs faster than the latter, one on a coarse grid a little slower
            speed = min(abs(w.celerity), math.sqrt(w.gravity * w.depth))
            need = max(need, w.start_time + PASSAGE_MARGIN * abs(along - w.x_shoal) / speed + MARGIN_S)
            continue
        if name == "crest_speed" and not any(u.wave == t.wave and u.quantity.name in ("break_x", "break_t")
                                             for u in targets):  # fmt: skip
            # the speed is read up to the water's breaking onset, or over the whole run where
            # it never breaks: only a break that a target asks for ends it early
            return case.spec.time.duration
        onset = w.breaking_time()
        if name == "break_t":
            onset = max(onset, t.value)
        if not math.isfinite(onset):
            return case.spec.time.duration  # a wave that is never cut: the whole run
        need = max(need, onset + BREAK_MARGIN_S)
    return min(need, case.spec.time.duration)


def achieved_values(path, targets, recorded=None):
    """Target -> what the run in ``path`` gave (a float, a breaker type, or None where it shows none).

    ``recorded``: the member record's ``response`` (wave 0, crest height as the peak), which the
    member measured as it ended; the targets it covers are read from it, not measured again.
    """
    import xarray as xr

    from ..analysis.response import measure_response

    responses = {} if recorded is None else {(0, None): recorded}
    for t in targets:
        key = (t.wave, t.at_x if t.quantity.name == "crest_height" else None)
        if key not in responses:
            with xr.open_dataset(path) as ds:
                responses[key] = measure_response(ds, t.wave, key[1]).as_record()
    out = {}
    for t in targets:
        r = responses[(t.wave, t.at_x if t.quantity.name == "crest_height" else None)]
        out[t] = r["breaker_type" if t.quantity.name == "breaker" else t.quantity.name]  # as_record: NaN as None
    return out


class Runs:
    """The search's ``evaluate``: candidates (Parameter -> value) to ``Trial`` objects.

    Args:
        case: the ``Case`` calibrated.
        targets: every target (searched and checked), for the duration and the measures.
        backend: ``grid`` or ``sph``.
        folder: the runs folder (created).
        device: the members' device (None: the first GPU, else the CPU).
        client: a ``distributed.Client`` to run the members on, or None for this process
            (both may be set after construction, once the workers are known).
        timeout: wall-clock limit of one run on dask (s), or None.
        echo: where a line per run goes.
    """

    def __init__(self, case, targets, backend, folder, device=None, client=None, timeout=None, echo=None):
        self.case = case
        self.targets = list(targets)
        self.backend = backend
        self.folder = folder
        self.device = device
        self.client = client
        self.timeout = timeout
        self.echo = echo or LOG.info
        self.count = 0

    def candidate(self, values):
        """The ``Member`` that runs the case with ``values`` (Parameter -> value), cut short."""
        raw = copy.deepcopy(self.case.raw)
        set_parameters(raw, values)
        where = f"the case with {_label(values)}"
        full = Case(validate_raw(raw, where), self.case.path, raw)
        raw.setdefault("time", {})["duration"] = needed_duration(full, self.targets)
        output = raw.setdefault("output", {})
        output.update(fields=["eta"], gauges=[], probes=[],
                      interval=min(full.spec.output.interval, FRAME_INTERVAL))  # fmt: skip
        spec = validate_raw(raw, where)
        parameters = {p.key: float(v) for p, v in values.items()}
        return Member(member_id(spec, self.backend), (), parameters, self.backend, Case(spec, self.case.path, raw))

    def __call__(self, points):
        try:
            (self.folder / MEMBERS_DIR).mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise UserError(f"--runs {self.folder}: cannot create the runs folder: {exc.strerror or exc}") from None
        members = [self.candidate(values) for values in points]
        files = [member_paths(self.folder, m) for m in members]
        todo = []
        for m, f in zip(members, files):
            f["case"].write_text(m.case.to_toml())
            if not S.is_finished(S.read_record(f["record"]), f["output"], m.case.spec.time.duration):
                todo.append((m, f))
        self._run(todo)
        trials = []
        for values, m, f in zip(points, members, files):
            record = S.read_record(f["record"]) or {"status": S.FAILED, "reason": "it left no status record"}
            if record["status"] not in (S.COMPLETED, S.BROKE):
                raise UserError(f"the short run with {_label(values)} {record['status']}: {record.get('reason')}; "
                                f"its case is {f['case']}, its log {f['log']}")  # fmt: skip
            achieved = achieved_values(f["output"], self.targets, record.get("response"))
            self._log(values, achieved, record, f)
            self.count += 1
            self.echo(f"run {self.count}: {_label(values)}: "
                      + ", ".join(f"{t.label} {t.show(achieved[t])}" for t in self.targets))  # fmt: skip
            trials.append(Trial(dict(values), achieved, str(f["output"])))
        return trials

    def _log(self, values, achieved, record, files):
        """Append the run to ``trials.jsonl`` in the runs folder: what it set, what it gave, where it ran."""
        entry = {"parameters": {p.key: float(v) for p, v in values.items()},
                 "achieved": {t.text: achieved[t] for t in self.targets},
                 **{k: record.get(k) for k in ("device", "cuda_visible_devices", "worker", "host")},
                 "output": str(files["output"].relative_to(self.folder))}  # fmt: skip
        with open(self.folder / TRIALS_NAME, "a") as log:
            log.write(json.dumps(entry) + "\n")

    def _run(self, todo):
        if self.client is None:
            from ..sweep.member import run_member

            for m, f in todo:
                Path(f["output"]).unlink(missing_ok=True)  # a fresh start, as on a worker
                run_member(f["case"], m.backend, self.device, f["output"], f["record"])
            return
        from distributed import wait

        from ..sweep.runner import submit_member

        futures = [submit_member(self.client, m, f, self.device, self.timeout) for m, f in todo]
        wait(futures)
        for future, (m, f) in zip(futures, todo):
            if future.status != "finished":  # the worker died under it: the record says so
                S.write_record(f["record"], {"status": S.FAILED, "reason": f"its dask worker was lost "
                                             f"({future.exception()!r})", "member": m.id})  # fmt: skip


def _label(values):
    return ", ".join(f"{p.key} = {v:.4g} {p.units}" for p, v in values.items())
