"""The shipped breakwater case (a sloping beach and cases/meshes/breakwater.stl), coarse, on both backends."""

import numpy as np
import pytest
import trimesh
import xarray as xr

import gridwaves.analysis  # noqa: F401  (registers ds.gridwaves)
from gridwaves.cli import main
from tests.conftest import CASES
from tests.meshes import depth_in_convex_mesh

CELL = 0.1


@pytest.mark.parametrize("backend", ["grid", "sph"])
def test_no_water_in_the_breakwater_and_the_wave_arrives(backend, tmp_path):
    out = tmp_path / f"bw_{backend}.nc"
    assert main(["run", "breakwater_3d", "--backend", backend, "--device", "cpu", "--out", str(out), "--no-preview",
                 "-q", "--set", f"domain.cell_size={CELL}", "--set", "time.duration=1.0", "--set",
                 "output.interval=0.1", "--set", 'output.fields=["eta", "particles"]']) == 0  # fmt: skip
    ds = xr.open_dataset(out)
    breakwater = trimesh.load(CASES / "meshes" / "breakwater.stl")
    allowed = {"grid": 0.5 * CELL, "sph": 0.0}[backend]
    for k in range(ds.sizes["time"]):
        p = ds.gridwaves.particles(k)
        depth = depth_in_convex_mesh(breakwater, np.stack([p.particle_x, p.particle_y, p.particle_z], axis=1))
        assert depth.max() <= allowed, f"frame {k}: a particle {depth.max():.3f} m inside the breakwater"
    # the swell has reached the offshore gauge by t = 1 s
    offshore = ds.gridwaves.series().gauge_eta.isel(station=0)
    assert float(offshore.max()) > 0.02
