"""The free-surface indicator of every frame as a NanoVDB volume, for volume renderers.

``gridwaves run --export vdb`` writes ``<out stem>_vdb/frame_NNNN.nvdb``: one float
grid per frame, the same closed field that the surface meshes are cut from
(``gridwaves.output.meshes.closed_field``: < 0 in water, solids and a one-cell border
outside the domain mirrored positive, a 2D slice extruded across y), with voxel
size = cell size and voxel (i, j, k) centred on cell (i - 1, j - 1, k - 1), in metres
in the case's frame (z up). On the grid backend the values are the level set's
signed distance (m); on SPH they are 0.5 - colour, which changes sign at the surface
but is not a distance.

Warp writes the files (``wp.Volume.save_to_nvdb``, zip-compressed), on the solver's
device; ``wp.Volume.load_from_nvdb`` reads them back. OpenVDB's own Python bindings are
not on PyPI (the ``pyopenvdb`` there is an unmaintained 2020 release), so no ``.vdb``
is written here; docs/rendering.md gives the conversion.
"""

from __future__ import annotations

import numpy as np

from ..errors import UserError
from .meshes import EXTRUDED_CELLS, _folder, closed_field


def indicator_volume(indicator, solid, cell, dimensions, device="cpu"):
    """The closed indicator of one frame as a Warp ``Volume`` (dense, float32).

    Args:
        indicator: (nx, ny, nz) indicator at cell centres, < 0 in water (NumPy or Warp).
        solid: (nx, ny, nz) booleans, cell centres inside solids.
        cell: cell size (m).
        dimensions: 2 or 3; a 2D slice is extruded over ``EXTRUDED_CELLS`` cells in y.
        device: Warp device for the volume.
    """
    import warp as wp

    if isinstance(indicator, wp.array):
        indicator = indicator.numpy()
    field = closed_field(np.asarray(indicator), solid, EXTRUDED_CELLS if dimensions == 2 else 1)
    # voxels beyond the padded field (Warp rounds the grid up to whole 8^3 leaves) are air
    return wp.Volume.load_from_numpy(field, min_world=(-0.5 * cell,) * 3, voxel_size=cell,
                                     bg_value=float(np.abs(field).max()), device=device)  # fmt: skip


class VdbExport:
    """Callback (every frame) writing the indicator of every frame as ``frame_NNNN.nvdb``.

    Args:
        case: the ``Case`` being run.
        folder: where the files go (created), e.g. ``<out stem>_vdb``.
    """

    def __init__(self, case, folder):
        from .previews import solid_cells

        self.case = case
        self.folder = _folder(folder)
        self.solid = solid_cells(case)

    def __call__(self, sim):
        dom = self.case.spec.domain
        volume = indicator_volume(sim.indicator(), self.solid, dom.cell_size, dom.dimensions, sim.device)
        path = self.folder / f"frame_{sim.frame_index:04d}.nvdb"
        try:
            volume.save_to_nvdb(str(path), codec="zip")
        except OSError as exc:
            raise UserError(f"cannot write {path}: {exc.strerror or exc}") from None
