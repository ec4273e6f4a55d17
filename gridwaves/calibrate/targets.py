"""Calibration targets: what the water should do, as ``gridwaves calibrate --target`` gives it.

One target is ``[WAVE:]QUANTITY=VALUE[+-TOL][@x=X]``:

- ``WAVE``: the wave's number in the case (from 0) or its name; default ``--wave``;
- ``QUANTITY``: one of ``QUANTITIES`` (crest_height, crest_speed, break_x, break_t,
  breaker), read from the run by ``gridwaves.analysis.response.measure_response``;
- ``VALUE``: a number in SI units (m, m/s, s), or a breaker type for ``breaker``;
- ``+-TOL``: how close counts as reached (default: the quantity's own, see
  ``Quantity.tolerance``);
- ``@x=X``: where (x in m) a crest height is read, as the crest passes (crest_height
  only; without it, the highest crest of the run).

``parse_target`` checks the text and the case it is for; each problem is one
``UserError`` naming the target and what to give instead.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass

from ..errors import UserError

@dataclass(frozen=True)
class Quantity:
    """One kind of target.

    Attributes:
        name: as written in a target.
        units: of its value ("" for the breaker type).
        what: a few words for messages and the help.
        at_x: whether it takes ``@x=X``.
        relative: default tolerance as a fraction of the target value, or None.
        cells: default tolerance in cells of the case's grid (the larger of the two
            defaults applies), or None.
    """

    name: str
    units: str
    what: str
    at_x: bool
    relative: float | None = None
    cells: float | None = None

    @property
    def categorical(self):
        return self.units == ""

    def tolerance(self, value, cell_size, frame_interval):
        """The default tolerance of a target of this quantity with ``value``.

        Crest heights and speeds: a fraction of the value (what a few-cell grid resolves
        of a crest), breaking positions: cells, breaking times: two frames of the short
        runs (the onset is seen at frames only).
        """
        if self.categorical:
            return 0.0
        if self.name == "break_t":
            return 2.0 * frame_interval
        parts = []
        if self.relative is not None:
            parts.append(self.relative * abs(value))
        if self.cells is not None:
            parts.append(self.cells * cell_size)
        return max(parts)


QUANTITIES = {q.name: q for q in (
    Quantity("crest_height", "m", "crest height above still water (at x, else the peak)", True, relative=0.05,
             cells=0.1),
    Quantity("crest_speed", "m/s", "crest speed up to the breaking onset", False, relative=0.03),
    Quantity("break_x", "m", "where the crest first overturns", False, cells=2.0),
    Quantity("break_t", "s", "when the crest first overturns", False),
    Quantity("breaker", "", "breaker type: spilling, plunging, surging or none (docs/response.md)", False),
)}  # fmt: skip

SYNTAX = "[WAVE:]QUANTITY=VALUE[+-TOL][@x=X]"
EXAMPLES = "crest_height=0.15@x=4.0, crest_speed=1.8, 1:break_x=3.2+-0.05, break_t=1.4, breaker=plunging"
_FORM = re.compile(r"^(?:(?P<wave>[^:=@]+):)?(?P<quantity>[A-Za-z_]+)=(?P<value>[^@]+?)(?:@(?P<at>.*))?$")


@dataclass(frozen=True)
class Target:
    """One parsed target.

    Attributes:
        text: as the user wrote it.
        wave: index of the wave in the case.
        quantity: the ``Quantity``.
        value: float, or a breaker type (str).
        tolerance: reached when |achieved - value| <= tolerance (0 for a breaker type:
            equal).
        at_x: where a crest height is read (x, m), or None.
    """

    text: str
    wave: int
    quantity: Quantity
    value: float | str
    tolerance: float
    at_x: float | None

    @property
    def label(self):
        at = "" if self.at_x is None else f"@x={self.at_x:g}"
        return f"wave {self.wave} {self.quantity.name}{at}"

    def reached(self, achieved):
        """Whether ``achieved`` (a float, a breaker type, or None) meets the target."""
        if achieved is None:
            return False
        if self.quantity.categorical:
            return achieved == self.value
        return abs(float(achieved) - self.value) <= self.tolerance

    def show(self, value):
        """``value`` of this target's quantity in words (``0.150 m``, ``plunging``)."""
        if value is None:
            return "none found"
        if self.quantity.categorical:
            return str(value)
        return f"{float(value):.4g} {self.quantity.units}"


def _bad(text, why):
    return UserError(f"--target {text!r}: {why}; a target is {SYNTAX}, e.g. {EXAMPLES} (docs/calibrate.md)")


def _number(text, part, what):
    try:
        value = float(part)
    except ValueError:
        raise _bad(text, f"{what} {part!r} is not a number") from None
    if not math.isfinite(value):
        raise _bad(text, f"{what} must be a finite number")
    return value


def _wave_index(text, given, case):
    waves = case.spec.wave
    names = ", ".join(f"{i} ({w.name})" if w.name else str(i) for i, w in enumerate(waves))
    if given.isdigit():
        index = int(given)
        if index >= len(waves):
            raise _bad(text, f"the case has no wave {index}; its waves are {names}")
        return index
    matches = [i for i, w in enumerate(waves) if w.name == given]
    if not matches:
        raise _bad(text, f"no wave is named {given!r}; the case's waves are {names}")
    return matches[0]


def parse_target(text, case, default_wave=0, frame_interval=None):
    """One ``--target`` text as a ``Target`` of ``case``.

    Args:
        text: the target, ``[WAVE:]QUANTITY=VALUE[+-TOL][@x=X]``.
        case: the ``Case`` being calibrated (its waves, grid and extent).
        default_wave: the wave of a target that names none (``--wave``), an index or name.
        frame_interval: output interval of the short runs (s), for the default
            tolerance of break_t; default the case's own.

    Raises:
        UserError: the text is not of that form, names an unknown quantity, wave or
            breaker type, or gives a tolerance or place that cannot be.
    """
    form = _FORM.match(text.strip())
    if form is None:
        raise _bad(text, "cannot read it")
    name = form["quantity"]
    quantity = QUANTITIES.get(name)
    if quantity is None:
        raise _bad(text, f"unknown quantity {name!r}; the quantities are {', '.join(QUANTITIES)}")
    given = form["wave"].strip().strip("\"'") if form["wave"] is not None else str(default_wave)  # a name may be quoted
    wave = _wave_index(text, given, case)
    value_text, _, tol_text = form["value"].partition("+-")
    at_x = None
    if form["at"] is not None:
        if not quantity.at_x:
            raise _bad(text, f"{name} takes no place (@x=...); only crest_height is read at a place")
        key, _, where = form["at"].partition("=")
        if key != "x" or not where:
            raise _bad(text, f"a place is written @x=X, X in m (got @{form['at']})")
        at_x = _number(text, where, "the place")
    if quantity.categorical:
        from ..analysis.response import BREAKER_TYPES

        if tol_text:
            raise _bad(text, "a breaker type takes no tolerance")
        if value_text not in BREAKER_TYPES:
            raise _bad(text, f"unknown breaker type {value_text!r}; the types are {', '.join(BREAKER_TYPES)}")
        return Target(text, wave, quantity, value_text, 0.0, None)
    value = _number(text, value_text, "the value")
    if value <= 0:
        raise _bad(text, f"{name} must be above 0 {quantity.units} (positions and speeds are along the wave's "
                         "direction of travel)")
    if tol_text:
        tolerance = _number(text, tol_text, "the tolerance")
        if tolerance <= 0:
            raise _bad(text, "the tolerance after +- must be above 0")
    else:
        interval = frame_interval if frame_interval is not None else case.spec.output.interval
        tolerance = quantity.tolerance(value, case.spec.domain.cell_size, interval)
    return Target(text, wave, quantity, value, tolerance, at_x)


def parse_targets(texts, case, default_wave=0, frame_interval=None):
    """Every ``--target`` of a calibration, checked together: at least one, none repeated."""
    if not texts:
        raise UserError(f"give at least one --target {SYNTAX}, e.g. --target {EXAMPLES.split(', ')[0]}")
    targets = [parse_target(t, case, default_wave, frame_interval) for t in texts]
    seen = {}
    for t in targets:
        key = (t.wave, t.quantity.name, t.at_x)
        if key in seen:
            raise UserError(f"--target {t.text!r} and --target {seen[key].text!r} set the same {t.label}; give it once")
        seen[key] = t
    return targets
