"""What no setting of a wave can reach: refused before the search, with the bound that stops it.

- **Crest speed.** A free crest runs at most at the solitary-wave speed sqrt(g (d + H)),
  and a solitary wave higher than about 0.78 d breaks (McCowan's limit), so no crest over
  a depth d travels faster than sqrt(1.78 g d): 2.09 m/s over d = 0.25 m. A forcing that
  runs faster outruns the water it lifts and leaves a low, slower swell (docs/scenes.md,
  the overtaking scene).
- **Crest height.** The water cannot rise above the tank's lid.
- **Places.** A crest height, speed or breaking position is read between the wave's
  shoaling point (where its force starts) and the wall it runs to, short of a sponge
  lining that wall (which absorbs the crest).
- **Times.** A breaking time lies after the wave's start and within the case duration.
"""

from __future__ import annotations

import math

from ..errors import UserError
from ..waves.model import Wave

# H / d of the highest solitary wave that does not break (McCowan 1894)
HIGHEST_SOLITARY = 0.78
_SIDES = {("x", 1): "x_max", ("x", -1): "x_min", ("y", 1): "y_max", ("y", -1): "y_min"}


def fastest_crest(wave: Wave):
    """The fastest free crest over the wave's depth, sqrt(g d (1 + 0.78)) (m/s)."""
    return math.sqrt(wave.gravity * wave.depth * (1.0 + HIGHEST_SOLITARY))


def along_wave(wave: Wave, x):
    """The position along the wave's direction (its x_shoal's coordinate) of the tank's ``x`` (m)."""
    cos = math.cos(math.radians(wave.direction))
    if abs(cos) < 1e-6:
        raise UserError(f"wave {wave.name!r} travels along y (direction {wave.direction:g} degrees), so it passes no "
                        "single x; give its targets without a place")  # fmt: skip
    return (x - wave.origin[0]) / cos


def travel_range(case, wave: Wave):
    """(lowest, highest) positions along the wave's direction (m, the ``x_shoal`` and
    ``x_break`` coordinate) where its crest can be read: from its shoaling point to the
    wall it runs to, short of a sponge on that wall; and what ends it, in words."""
    spec = case.spec
    theta = math.radians(wave.direction)
    sign = 1.0 if wave.celerity >= 0 else -1.0
    ux, uy = sign * math.cos(theta), sign * math.sin(theta)
    x0, y0 = wave.origin
    exits = []
    for axis, u, start, extent in (("x", ux, x0, spec.domain.length), ("y", uy, y0, spec.domain.width)):
        if axis == "y" and spec.domain.dimensions == 2 or abs(u) < 1e-12:
            continue
        wall = extent if u > 0 else 0.0
        exits.append(((wall - start) / u, _SIDES[(axis, 1 if u > 0 else -1)]))
    reach, side = min(exits)
    sponge = max((s.width for s in spec.sponge if s.side == side), default=0.0)
    # a crest with c < 0 runs backwards along the wave's direction
    end = sign * (reach - sponge / max(abs(ux) if side.startswith("x") else abs(uy), 1e-12))
    what = f"the sponge on {side}, from {end:g} m" if sponge > 0 else f"the wall {side}, at {end:g} m"
    return min(wave.x_shoal, end), max(wave.x_shoal, end), what


def refuse_unreachable(targets, case, waves):
    """Raise ``UserError`` for the first target that no wave setting can reach, naming the bound.

    Args:
        targets: the ``Target`` list.
        case: the ``Case``.
        waves: its resolved waves (``gridwaves.waves.resolve_waves``).
    """
    spec = case.spec
    for t in targets:
        w = waves[t.wave]
        name = t.quantity.name
        if name == "crest_speed" and t.value > (limit := fastest_crest(w)):
            raise UserError(
                f"--target {t.text!r}: no crest over d = {w.depth:g} m travels faster than {limit:.2f} m/s at "
                f"these settings: a free crest runs at most at the solitary-wave speed sqrt(g (d + H)), and one "
                f"higher than H = {HIGHEST_SOLITARY} d breaks; a faster forcing outruns the water it lifts")
        if name == "crest_height" and t.value >= (room := spec.domain.height - spec.water.level):
            raise UserError(f"--target {t.text!r}: the tank's lid is {room:g} m above the still water "
                            "(domain.height - water.level); no crest rises to it")  # fmt: skip
        if t.quantity.categorical:
            continue
        first, last, end = travel_range(case, w)
        x = t.at_x if t.at_x is not None else (t.value if name == "break_x" else None)
        place = None if x is None else along_wave(w, x)
        if place is not None and not first <= place <= last:
            short = (place < first) == (w.celerity > 0)  # on the near side of the shoaling point
            bound = f"the wave's force starts at its x_shoal = {w.x_shoal:g} m" if short else f"its crest ends at {end}"
            raise UserError(f"--target {t.text!r}: x = {x:g} m is out of the wave's reach: {bound}")
        if name == "break_t":
            if t.value <= w.start_time:
                raise UserError(f"--target {t.text!r}: the wave starts at t = {w.start_time:g} s (its start_time)")
            if t.value >= spec.time.duration:
                raise UserError(f"--target {t.text!r}: the case ends at t = {spec.time.duration:g} s; raise "
                                "time.duration to see a later break")  # fmt: skip
