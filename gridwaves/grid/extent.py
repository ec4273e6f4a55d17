"""How much of the box's height the grid solver stores: the water's reach, grown as it rises.

The cells far above the water are air, and a step changes nothing there: the level set is
clamped to +band, the faces are empty, no pressure unknown lies there. So the solver
allocates its grid arrays only up to ``top`` cells from the bed of the box: the highest
water at t = 0, room for the waves' crests, and ``margin`` cells above them. A scene whose
water is a thin layer in a tall box then needs memory for the layer, not for the box.
The box itself stays the case's: its walls, and its top for the particles (``box_hi``).

The stored part is air from ``margin`` cells below its top upwards, so a step in it does
what it does in the whole box: the level set's reach (``band_cells`` + 2 cells), the
velocity extrapolation's (4 layers) and the active tiles' neighbour tile all end below
its top. Every ``GROWTH_EVERY`` steps the solver reads its highest particle (with the
largest speed, in one read); when the particle is within ``margin`` cells of the top, the
arrays are allocated taller, by whole tiles, and the carried state is put back into them
(``FlipSolver.grow``), the new cells taking the air of the old top cells. A particle moves
less than ``max(2, 2 cfl)`` cells a step (``FlipSolver.health`` stops a run that breaks
that), and the margin holds ``GROWTH_EVERY`` such steps on top of those reaches.

Heights are multiples of a tile, so the tiles of the stored part are the box's.
"""

from __future__ import annotations

import math

from ..geometry import initial_water_top
from .extrapolation import LAYERS as EXTRAPOLATION_LAYERS
from .tiles import TILE

GROWTH_EVERY = 4
CREST_ROOM = 1.0  # the crests' room above the still water, in wave heights (a solitary crest): growth covers more


def margin_cells(case):
    """Cells of air the stored part keeps above its highest particle."""
    reach = max(case.spec.grid.band_cells + 2, EXTRAPOLATION_LAYERS) + TILE
    travel = GROWTH_EVERY * max(2, math.ceil(2.0 * case.spec.time.cfl))
    return reach + travel


def _whole_tiles(cells, nz):
    return min(nz, TILE * math.ceil(cells / TILE))


def initial_top(case):
    """Cells of the box's height the solver stores at t = 0 (at most the box's nz)."""
    from ..waves import load_waves

    dom = case.spec.domain
    crest = CREST_ROOM * max((w.height for w in load_waves(case)), default=0.0)
    water = initial_water_top(case) + crest
    return _whole_tiles(math.ceil(water / dom.cell_size) + margin_cells(case), dom.shape[2])


def grown_top(case, highest, top):
    """The stored height (cells) for a highest particle at ``highest`` (m): ``top`` while the
    particle is ``margin`` cells below it, else the particle's cell, the margin and a tile more."""
    dom = case.spec.domain
    cell = math.floor(highest / dom.cell_size) if math.isfinite(highest) else dom.shape[2]
    if cell + margin_cells(case) < top or top >= dom.shape[2]:
        return top
    return _whole_tiles(cell + margin_cells(case) + TILE, dom.shape[2])
