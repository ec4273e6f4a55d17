"""Cases that are valid but do little or nothing: the warnings ``check`` and ``run`` print.

The schema (``gridwaves.case``) refuses what cannot run; what is left here can run and
is legal, but a user who wrote it almost surely meant something else: water put inside
a block (removed at t = 0), a bed above the water, a wave that breaks before it forms or
starts after the run ends, a gauge inside a solid.
"""

from __future__ import annotations

import numpy as np

from .geometry import solid_distance, water_volume_estimate


def _overlap(a, b):
    return all(lo_a < hi_b and lo_b < hi_a for lo_a, hi_a, lo_b, hi_b in zip(a.min, a.max, b.min, b.max))


def case_warnings(case):
    """What in ``case`` does nothing useful, as ``key: why`` lines (empty for a sound case)."""
    spec = case.spec
    dom = spec.domain
    out = []
    hi = (dom.length, dom.height) if dom.dimensions == 2 else (dom.length, dom.width, dom.height)
    for i, block in enumerate(spec.block):
        if all(lo <= 0.0 and top >= h for lo, top, h in zip(block.min, block.max, hi)):
            out.append(f"block[{i}]: fills the whole domain; there is no room for water")
    for i, column in enumerate(spec.column):
        for j, block in enumerate(spec.block):
            if _overlap(column, block):
                out.append(f"column[{i}]: overlaps block[{j}]; the water inside the block is removed at t = 0")
    level = spec.water.level
    if level > 0.0:
        xs = np.union1d(np.linspace(0.0, dom.length, 1025), [p[0] for p in spec.bed.profile])
        lowest = float(np.min(spec.bed.elevation(xs[(xs >= 0.0) & (xs <= dom.length)])))
        if lowest >= level:
            out.append(f"water.level: the bed is at or above the water ({lowest:.4g} m at its lowest, the level "
                       f"{level} m) everywhere: there is no still water")  # fmt: skip
    if not out and water_volume_estimate(case) == 0.0:
        out.append("water: the case holds no water at t = 0 (no still water, [[column]] or [[solitary]] outside "
                   "the bed and blocks)")  # fmt: skip
    for i, w in enumerate(spec.wave):
        if w.start_time >= spec.time.duration:
            out.append(f"wave[{i}].start_time: {w.start_time} s is not before the end of the run "
                       f"(time.duration = {spec.time.duration} s); the wave never acts")  # fmt: skip
        if w.x_break is not None and (w.x_break - w.x_shoal) * w.speed < 0:
            towards = "+" if w.speed > 0 else "-"
            out.append(f"wave[{i}].x_break: {w.x_break} m lies behind x_shoal ({w.x_shoal} m) for a crest "
                       f"travelling towards {towards}x'; the wave breaks as it starts and never forms")  # fmt: skip
    for i, g in enumerate(spec.output.gauges):
        y = g[1] if len(g) > 1 else 0.0
        if level > 0.0 and solid_distance(case, np.array(g[0]), np.array(y), np.array(level)) < 0.0:
            out.append(f"output.gauges[{i}]: {list(g)} is inside a solid at the still-water level; "
                       "the gauge sees no surface there")  # fmt: skip
    return out
