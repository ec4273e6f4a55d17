"""Live control of the waves of a running case, and the replay case it leaves behind.

``gridwaves run CASE --control FILE`` watches FILE, a TOML file of ``[[wave]]`` tables
in the case format, while the case runs: the headless form of the seed paper's
interactive editing (section 3.3, "Generation and Control of Waves"). Whenever the
file changes (modification time or size, looked at before a step, at most every
``CHECK_INTERVAL`` s of wall time) it is read, its wave list replaces the whole wave
list of the case (validated by the case schema, on the resolved case with its wave
list replaced) and the solver uses it from the next step (``solver.set_waves``).
An invalid file is reported in one line and the previous waves stay. Every change is
logged to stderr and appended to the output file's ``history``. docs/live_control.md
describes the file and the replay.

At the end the run writes the replay case, the paper's export: the case with every
applied change written into its waves, so that running it reproduces the controlled
run. A change at time T, applied from the step that starts at T, is written as

- every wave that stops at T keeps its parameters and gets a height curve that
  falls to 0 between the last step before T and T;
- every wave that starts at T gets a height curve that rises from 0 there;
- waves present before and after unchanged carry on untouched.

A wave of height factor 0 exerts no force (the model's shape factor vanishes), and
the ramp lies strictly inside the step before T, so every step of the replay sees
the same forces as the controlled run did: the step before T the old waves, the
step at T the new ones. The ramp is half a step long, centred in that step, well
clear of both step times even in float32. Start times, celerity curves and crest
positions are left as written, so a changed wave continues from where its crest is.
"""

from __future__ import annotations

import datetime as _dt
import json
import math
import sys
import time as _time
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .case import Case, validate_raw
from .errors import UserError
from .waves import load_waves, polyline_value

CHECK_INTERVAL = 0.25  # s of wall time between looks at the control file


@dataclass(frozen=True)
class Switch:
    """When a wave starts or stops under control.

    Attributes:
        time: simulated time from which the new wave list applied (s).
        step: length of the step before it (s); 0 when the change came before the first step.
    """

    time: float
    step: float

    def ramp(self, start_time):
        """The (begin, end) of the height ramp, in the wave's own time since ``start_time`` (s).

        The middle half of the step before the switch: both step times lie a quarter
        step away from it.
        """
        return self.time - 0.75 * self.step - start_time, self.time - 0.25 * self.step - start_time


@dataclass
class Segment:
    """One wave table over the stretch of the run in which it was in force."""

    table: dict
    label: str
    on: Switch | None = None
    off: Switch | None = None


def _ramp_factor(tau, on, off):
    """The on/off gate at wave time tau: 0 before ``on``, 1 inside, 0 after ``off`` (linear ramps)."""
    f = 1.0
    if on is not None:
        f *= min(1.0, max(0.0, (tau - on[0]) / (on[1] - on[0])))
    if off is not None:
        f *= min(1.0, max(0.0, (off[1] - tau) / (off[1] - off[0])))
    return f


def gated_curve(curve, on=None, off=None):
    """A height curve times an on/off gate, as a polyline.

    Args:
        curve: (time, factor) points of the wave's height curve, or None (factor 1).
        on, off: (begin, end) of the rising and the falling ramp in wave time (s), or None.

    Returns:
        The polyline: the curve's own points between the ramps, and the ramp ends
        (factor 0 outside), so that it equals the curve wherever the gate is 1.
    """
    knots = {float(p[0]) for p in curve} if curve else set()
    for ramp in (on, off):
        if ramp is not None:
            knots.update(ramp)
    lo = on[0] if on is not None else -math.inf
    hi = off[1] if off is not None else math.inf
    points = []
    for k in sorted(x for x in knots if lo <= x <= hi):
        value = 1.0 if not curve else float(polyline_value(curve, k))
        points.append([round(k, 9), value * _ramp_factor(k, on, off)])
    return points


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    return repr(v)


def _toml_keys(table, prefix=""):
    """``key = value`` lines of a table, its sub-tables as dotted keys (``curves.height = ...``)."""
    lines = []
    for k, v in table.items():
        if isinstance(v, dict):
            lines += _toml_keys(v, f"{prefix}{k}.")
        elif not (isinstance(v, (list, tuple)) and len(v) == 0):
            lines.append(f"{prefix}{k} = {_toml_value(v)}")
    return lines


def format_toml(data):
    """A case-like table as compact TOML: one line per key, arrays inline, as the shipped cases are written.

    Top-level tables become ``[name]`` sections and lists of tables ``[[name]]`` entries.
    """
    simple = {k: v for k, v in data.items() if not isinstance(v, dict) and not _is_tables(v)}
    out = _toml_keys(simple)
    for k, v in data.items():
        if isinstance(v, dict):
            out += ["", f"[{k}]", *_toml_keys(v)]
        elif _is_tables(v):
            for entry in v:
                out += ["", f"[[{k}]]", *_toml_keys(entry)]
    return "\n".join(out).lstrip("\n") + "\n"


def _is_tables(v):
    return isinstance(v, (list, tuple)) and len(v) > 0 and all(isinstance(x, dict) for x in v)


def _one_line(message):
    return "; ".join(part.strip() for part in str(message).splitlines() if part.strip())


def _log(message):
    """A line on stderr that does not tear the progress bar."""
    from tqdm import tqdm

    tqdm.write(message, file=sys.stderr)


def append_history(path, line):
    """Append a dated line to the ``history`` attribute of a NetCDF file (on the writer
    thread, after the frames handed to it: HDF5 takes one thread at a time)."""
    from .output.background import on_writer
    from .output.netcdf import append_history as add_line

    on_writer(add_line, path, f"{_dt.datetime.now(_dt.timezone.utc).strftime('%Y-%m-%dT%H:%M:%SZ')} {line}")


def _changes(old, new):
    """A short description of how wave list ``new`` differs from ``old`` (lists of tables)."""
    parts = []
    for i in range(max(len(old), len(new))):
        if i >= len(old):
            parts.append(f"wave[{i}] added")
        elif i >= len(new):
            parts.append(f"wave[{i}] removed")
        elif old[i] != new[i]:
            keys = sorted(set(old[i]) | set(new[i]))
            diffs = [f"{k} {old[i].get(k, '-')} -> {new[i].get(k, '-')}" for k in keys if old[i].get(k) != new[i].get(k)]
            parts.append(f"wave[{i}] " + ", ".join(diffs))
    return "; ".join(parts) or "no change"


class LiveControl:
    """The ``before_step`` callback that applies a control file to a running solver.

    Wave lists handed to ``submit`` (the studio's edits) are applied the same way,
    before the next step, and enter the replay case like the file's.

    Args:
        path: the control file; created with the case's waves when missing; None to
            watch no file (changes come through ``submit`` only).
        case: the ``Case`` being run.
        output: the run's NetCDF file, whose ``history`` logs each change (or None).
        interval: wall-clock seconds between looks at the file (0: before every step).
    """

    def __init__(self, path, case, output=None, interval=CHECK_INTERVAL):
        self.path = None if path is None else Path(path)
        self.case = case
        self.output = output
        self.interval = interval
        self.base = case.spec.model_dump(mode="json", exclude_none=True)
        self.current = list(self.base.get("wave", []))
        self.segments = [Segment(t, t.get("name") or f"wave{i}") for i, t in enumerate(self.current)]
        self.changes = []  # (Switch, description, the wave tables from then on)
        self._last_look = -math.inf
        self._last_time = None
        self._step_ending = {}  # simulated time: length of the step that ended there (s)
        self._submitted = None  # (tables, waves) handed to submit(), applied before the next step
        self._stamp = None  # read the file before the first step
        if self.path is None:
            return
        if self.path.is_dir():
            raise UserError(f"--control {self.path}: is a directory; give a file name")
        if not self.path.exists():
            self._write_template()

    def _write_template(self):
        head = (f"# Live control of {self.case.path or self.case.name}: the waves of the run.\n"
                "# Edit and save; the whole wave list is replaced from the next step (docs/live_control.md).\n\n")  # fmt: skip
        try:
            self.path.write_text(head + format_toml({"wave": self.current}))
        except OSError as exc:
            raise UserError(f"--control {self.path}: cannot write it: {exc.strerror or exc}") from None

    def _stat(self):
        try:
            st = self.path.stat()
        except OSError:
            return None
        return st.st_mtime_ns, st.st_size

    def __call__(self, solver):
        t = solver.time
        if self._last_time is not None and t < self._last_time:
            self._rewound(t)
        elif self._last_time is not None and t > self._last_time:
            self._step_ending[t] = t - self._last_time
            # a retry goes back at most to the last frame: older steps are not needed
            horizon = t - 2.0 * self.case.spec.output.interval
            self._step_ending = {k: v for k, v in self._step_ending.items() if k >= horizon}
        self._last_time = t
        step = self._step_ending.get(t, 0.0)
        if self._submitted is not None:
            (tables, waves), self._submitted = self._submitted, None
            if tables != self.current:
                solver.set_waves(waves)
                self._record(Switch(t, step), tables, "the studio")
            return
        if self.path is None:
            return
        now = _time.perf_counter()
        if now - self._last_look < self.interval:
            return
        self._last_look = now
        stamp = self._stat()
        if stamp == self._stamp:
            return
        self._stamp = stamp
        if stamp is None:
            _log(f"gridwaves: control file {self.path} is gone (t = {t:.4g} s); keeping the current waves")
            return
        try:
            tables, waves = self.read()
        except UserError as exc:
            _log(f"gridwaves: control file {self.path} (t = {t:.4g} s): {_one_line(exc)}; keeping the previous waves")
            return
        if tables == self.current:
            return
        solver.set_waves(waves)
        self._record(Switch(t, step), tables, self.path)

    def _rewound(self, t):
        """The driver went back to time t (a retry restores the state and the waves of a frame):
        forget the changes from t on and apply the file again from there."""
        while self.changes and self.changes[-1][0].time >= t:
            switch, _, _ = self.changes.pop()
            self.segments = [s for s in self.segments if s.on is not switch]
            for s in self.segments:
                if s.off is switch:
                    s.off = None
        self.current = self.changes[-1][2] if self.changes else list(self.base.get("wave", []))
        self._last_look = -math.inf
        self._stamp = None

    def read(self):
        """The control file's wave tables (resolved, as the case stores them) and their ``Wave`` objects.

        Raises:
            UserError: the file is unreadable, not TOML, holds more than waves, or its waves are invalid.
        """
        try:
            raw = tomllib.loads(self.path.read_text())
        except (OSError, UnicodeDecodeError) as exc:
            raise UserError(f"cannot read it: {getattr(exc, 'strerror', None) or exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise UserError(f"not valid TOML: {exc}") from None
        extra = sorted(set(raw) - {"wave"})
        if extra:
            raise UserError(f"only [[wave]] tables belong in a control file; found {', '.join(extra)}")
        if "wave" not in raw:
            raise UserError("no [[wave]] tables (write wave = [] to remove every wave)")
        if not isinstance(raw["wave"], list):
            raise UserError("wave must be an array of tables ([[wave]])")
        try:
            return self.validate(raw["wave"])
        except UserError as exc:
            raise UserError(f"invalid: {exc}") from None

    def validate(self, wave_tables):
        """Wave tables checked by the case schema, on the case with its wave list replaced.

        Returns:
            The tables resolved as the case stores them, and their ``Wave`` objects.

        Raises:
            UserError: the schema's message in one line, naming the key (``wave[0].height: ...``).
        """
        try:
            spec = validate_raw({**self.base, "wave": wave_tables}, "the wave list")
        except UserError as exc:
            # the first line names the source, which the caller's message already does
            raise UserError(_one_line("\n".join(str(exc).splitlines()[1:]))) from None
        waves = load_waves(Case(spec, self.case.path, {**self.base, "wave": wave_tables}))
        return [w.model_dump(mode="json", exclude_none=True) for w in spec.wave], waves

    def submit(self, wave_tables):
        """Replace the whole wave list from the next step (the studio's edits).

        Returns:
            The resolved tables that will apply.

        Raises:
            UserError: the list is invalid (the schema's message); nothing changes.
        """
        self._submitted = self.validate(wave_tables)
        return self._submitted[0]

    def _record(self, switch, tables, source):
        description = _changes(self.current, tables)
        active = [s for s in self.segments if s.off is None]
        for i, table in enumerate(tables):
            same = next((s for s in active if s.table == table), None)
            if same is not None:
                active.remove(same)  # unchanged: it carries on
                continue
            self.segments.append(Segment(table, table.get("name") or f"wave{i}", on=switch))
        for s in active:
            s.off = switch
        self.current = tables
        self.changes.append((switch, description, tables))
        line = f"live control: t = {switch.time:.6g} s, waves from {source}: {description}"
        _log(f"gridwaves: {line}")
        if self.output is not None:
            append_history(self.output, f"gridwaves {line}")

    # ---- the replay case ------------------------------------------------------------

    def replay_tables(self):
        """The wave tables of the replay case: every segment, gated to the stretch it was in force."""
        out = []
        for s in self.segments:
            start = s.table.get("start_time", 0.0)
            # a switch before the first step needs no ramp: the wave is simply there or not
            on = s.on if s.on is not None and s.on.step > 0 and start < s.on.time else None
            off = s.off if s.off is not None and s.off.step > 0 else None
            if (s.off is not None and off is None) or (off is not None and start >= off.time):
                continue  # removed before it exerted any force
            table = dict(s.table)
            if on or off:
                curves = dict(table.get("curves", {}))
                curves["height"] = gated_curve(curves.get("height"), on and on.ramp(start), off and off.ramp(start))
                table["curves"] = curves
                span = [f"from {on.time:.6g} s" if on else "", f"until {off.time:.6g} s" if off else ""]
                table["name"] = f"{s.label} ({' '.join(p for p in span if p)})"
            out.append(table)
        return out

    def replay_text(self):
        """The replay case as TOML text, with a header naming the changes."""
        raw = {**self.base, "wave": self.replay_tables()}
        # cannot fail for a valid run: every table came from a validated case
        validate_raw(raw, "the replay case")
        source = self.path or "the studio"
        head = [f"# Replay of {self.case.path or self.case.name} under live control from {source}.",
                "# Waves that changed while it ran end (height curve to 0) and start (height curve from 0)",
                "# within the step before each change; see docs/live_control.md. Changes:"]  # fmt: skip
        head += [f"#   t = {sw.time:.6g} s: {d}" for sw, d, _ in self.changes] or ["#   none"]
        return "\n".join(head) + "\n\n" + format_toml(raw)

    def write_replay(self, path):
        """Write the replay case to ``path``; returns the path."""
        path = Path(path)
        try:
            path.write_text(self.replay_text())
        except OSError as exc:
            raise UserError(f"cannot write the replay case {path}: {exc.strerror or exc}") from None
        return path
