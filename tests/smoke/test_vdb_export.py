"""``gridwaves run --export vdb``: NanoVDB files that Warp reads back with the level set of each frame."""

import numpy as np
import warp as wp
import xarray as xr

from gridwaves.case import load_case
from gridwaves.cli import main
from gridwaves.output.previews import solid_cells
from gridwaves.shipped import shipped_file


@wp.kernel
def lookup(volume: wp.uint64, ijk: wp.array(dtype=wp.vec3i), out: wp.array(dtype=float)):
    t = wp.tid()
    out[t] = wp.volume_lookup_f(volume, ijk[t][0], ijk[t][1], ijk[t][2])


def test_level_set_of_every_frame_reads_back(tmp_path, cpu):
    sets = ["domain.cell_size=0.04", "time.duration=0.2", "output.interval=0.1", 'output.fields=["eta", "phi"]',
            "bed.profile=[[0.0, 0.0], [3.0, 0.0], [6.0, 0.15]]"]  # fmt: skip
    out = tmp_path / "run.nc"
    assert main(["run", "plunging_2d", "--device", "cpu", "--out", str(out), "--no-preview", "-q", "--export", "vdb",
                 *(a for s in sets for a in ("--set", s))]) == 0  # fmt: skip
    ds = xr.open_dataset(out)
    files = sorted((tmp_path / "run_vdb").glob("*.nvdb"))
    assert [f.name for f in files] == ["frame_0000.nvdb", "frame_0001.nvdb", "frame_0002.nvdb"]
    water = ~solid_cells(load_case(shipped_file("cases", "plunging_2d"), sets))[:, 0, :]
    phi = ds.phi.transpose("time", "x", "y", "z").values[:, :, 0, :]
    h = float(ds.x[1] - ds.x[0])
    for k, f in enumerate(files):
        with open(f, "rb") as stream:
            volume = wp.Volume.load_from_nvdb(stream, device=cpu)
        info = volume.get_grid_info()
        np.testing.assert_allclose(volume.get_voxel_size(), (h, h, h), rtol=1e-6)
        np.testing.assert_allclose(np.array(info.translation), (-h / 2,) * 3, rtol=1e-5)  # voxel 1 = cell 0
        i, kk = np.nonzero(water)
        for j in (1, 5, 10):  # the slice, extruded across y
            ijk = np.stack([i + 1, np.full(i.size, j), kk + 1], axis=1).astype(np.int32)
            values = wp.zeros(len(ijk), dtype=float, device=cpu)
            wp.launch(lookup, len(ijk), [volume.id, wp.array(ijk, dtype=wp.vec3i, device=cpu), values], device=cpu)
            np.testing.assert_allclose(values.numpy(), phi[k][water], atol=1e-6)
        # a voxel outside the domain is air, so the water is closed at the walls
        border = wp.zeros(1, dtype=float, device=cpu)
        wp.launch(lookup, 1, [volume.id, wp.array([[0, 3, 2]], dtype=wp.vec3i, device=cpu), border], device=cpu)
        assert border.numpy()[0] > 0 > phi[k][0, 2]
