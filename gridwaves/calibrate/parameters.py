"""Which wave parameter moves for which target, its search bounds, and setting it in a case.

| target       | moves                                                             |
| ------------ | ----------------------------------------------------------------- |
| crest_height | H (``height``)                                                    |
| crest_speed  | c (``celerity``; ``omega`` where the case gives omega, omega_dt kept) |
| break_x      | ``x_break`` (a ``break_time`` is replaced by it)                   |
| break_t      | ``x_break``, or ``start_time`` where break_x moves x_break           |
| breaker      | H, where it is the only target; else it is checked, not searched   |

Each target of a wave moves a parameter of its own (targets with fewer choices are served
first), so the search has as many unknowns as equations. The bounds keep every candidate
a case the solvers run: H from 0.05 d to 3 d (below the lid), c from 0.1 to 2 sqrt(g d),
x_break from one depth past the shoaling point to the end of the wave's reach
(``limits.travel_range``), start_time from 0 to half the duration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import UserError
from ..waves.model import NO_BREAK
from .limits import travel_range

MOVES = {"crest_height": ("height",), "crest_speed": ("celerity",), "break_x": ("x_break",),
         "break_t": ("x_break", "start_time"), "breaker": ("height",)}  # fmt: skip


@dataclass(frozen=True)
class Parameter:
    """One wave parameter the search moves.

    Attributes:
        wave: index of the wave in the case.
        name: ``height``, ``celerity``, ``x_break`` or ``start_time`` (as in the
            resolved wave, ``gridwaves.waves.model.Wave``).
        start: its value in the case.
        lower, upper: search bounds.
        units: for printing.
        bounds_why: what sets (lower, upper), in words.
        slope: how the target's quantity follows the parameter, for a first step from
            the start: d(quantity)/d(parameter), or None for in proportion (a crest
            twice as high for twice the force).
    """

    wave: int
    name: str
    start: float
    lower: float
    upper: float
    units: str
    bounds_why: tuple[str, str]
    slope: float | None

    @property
    def key(self):
        return f"wave.{self.wave}.{self.name}"

    def clip(self, value):
        return min(max(value, self.lower), self.upper)


def _bounds(name, case, wave):
    spec = case.spec
    d, g = wave.depth, wave.gravity
    if name == "height":
        room = 0.9 * (spec.domain.height - spec.water.level)
        upper = (3.0 * d, "3 d") if 3.0 * d < room else (room, "90 % of the room under the lid")
        return 0.05 * d, upper[0], "m", ("0.05 d", upper[1])
    if name == "celerity":
        c = math.sqrt(g * d)
        if wave.celerity > 0:
            return 0.1 * c, 2.0 * c, "m/s", ("0.1 sqrt(g d)", "2 sqrt(g d)")
        return -2.0 * c, -0.1 * c, "m/s", ("-2 sqrt(g d)", "-0.1 sqrt(g d)")
    if name == "x_break":
        first, last, end = travel_range(case, wave)
        if wave.celerity > 0:
            return first + d, last, "m", ("one depth past x_shoal", end)
        return first, last - d, "m", (end, "one depth before x_shoal")
    return 0.0, 0.5 * spec.time.duration, "s", ("0", "half the duration")


def _slope(quantity, name, wave):
    if name in ("height", "celerity"):
        return None
    if quantity == "break_t" and name == "x_break":
        return 1.0 / abs(wave.celerity)  # the break comes later by the time the crest takes to get there
    if quantity == "break_x":
        return math.cos(math.radians(wave.direction))  # break_x is the tank's x, x_break along the wave
    return 1.0


def _start(name, case, wave):
    lo, hi, _, _ = _bounds(name, case, wave)
    value = getattr(wave, name)
    if name == "x_break" and abs(value) >= NO_BREAK:  # a wave that never breaks: start mid-way
        return 0.5 * (lo + hi)
    return min(max(float(value), lo), hi)


def assign(targets, case, waves):
    """The parameter each target moves, and the targets that are only checked.

    Returns:
        (pairs, checks): ``pairs`` a list of (target, Parameter) in target order;
        ``checks`` the breaker-type targets given beside others (read, not searched).

    Raises:
        UserError: a wave has more targets than parameters to serve them.
    """
    alone = len(targets) == 1
    searched = [t for t in targets if alone or not t.quantity.categorical]
    checks = [t for t in targets if t not in searched]
    taken, chosen = set(), {}
    for t in sorted(searched, key=lambda t: len(MOVES[t.quantity.name])):
        free = [name for name in MOVES[t.quantity.name] if (t.wave, name) not in taken]
        if not free:
            rivals = [u.text for u in chosen if u.wave == t.wave]
            raise UserError(f"--target {t.text!r}: wave {t.wave}'s other targets ({', '.join(rivals)}) already move "
                            f"{' and '.join(MOVES[t.quantity.name])}; each target of a wave moves a parameter of its "
                            "own (docs/calibrate.md)")  # fmt: skip
        name = free[0]
        taken.add((t.wave, name))
        w = waves[t.wave]
        lower, upper, units, why = _bounds(name, case, w)
        chosen[t] = Parameter(t.wave, name, _start(name, case, w), lower, upper, units, why,
                              _slope(t.quantity.name, name, w))
    return [(t, chosen[t]) for t in searched], checks


def set_parameters(raw, values):
    """Put parameter values into a case's raw tables (in place).

    Args:
        raw: the case as parsed TOML (``Case.raw``), whose ``wave`` list is changed.
        values: ``Parameter`` -> value.
    """
    for p, value in values.items():
        table = raw["wave"][p.wave]
        value = float(value)
        if p.name == "celerity" and "omega" in table:
            table["omega"] = value * table["omega_dt"]  # the paper's spelling, kept
        elif p.name == "x_break":
            table.pop("break_time", None)
            table["x_break"] = value
        else:
            table[p.name] = value
