"""The force of still water on a submerged block is its buoyancy rho g V, upwards, with no
horizontal force or moment about its centre, on both backends; the loads are a time series
of every step in the output's group "series"."""

import numpy as np
import pytest
import xarray as xr

import gridwaves.analysis  # noqa: F401  (registers ds.gridwaves)
from gridwaves.cli import main

CELL = 1.0 / 32  # m; binary fractions put the block's faces exactly on cell faces
BLOCK = ((2.0, 0.0625), (2.5, 0.15625))  # (x, z) corners, m; 0.2 m of still water over a flat bed
RHO, G = 1000.0, 9.81


@pytest.mark.parametrize("backend", ["grid", "sph"])
def test_a_submerged_block_feels_its_buoyancy(backend, tmp_path):
    out = tmp_path / f"block_{backend}.nc"
    (x0, z0), (x1, z1) = BLOCK
    assert main(["run", "swell_2d", "--backend", backend, "--device", "cpu", "--out", str(out), "--no-preview", "-q",
                 "--set", "wave=[]", "--set", f"domain.cell_size={CELL}", "--set", "time.duration=0.4",
                 "--set", "output.interval=0.1", "--set", 'output.fields=["eta"]', "--set", "output.gauges=[]",
                 "--set", f"block=[{{min = [{x0}, {z0}], max = [{x1}, {z1}]}}]"]) == 0  # fmt: skip
    fields = xr.open_dataset(out)
    ds = fields.gridwaves.series()
    assert list(ds.body_name.values) == ["block0"] and ds.sizes["time"] == int(fields.steps[-1]) + 1
    np.testing.assert_allclose([ds.body_x.item(), ds.body_z.item()], [(x0 + x1) / 2, (z0 + z1) / 2])
    buoyancy = RHO * G * (x1 - x0) * (z1 - z0)  # N per metre of width
    assert ds.force_z.attrs["units"] == "N m-1"
    # every step after the start-up; SPH's pressures vary from step to step by a good part
    # of themselves (its density solve), so its steps' mean is what is compared
    later = ds.sel(time=ds.time > ds.time[0] + np.timedelta64(100, "ms")).isel(body=0)
    dt = np.diff(ds.time.values).astype(float)[-later.sizes["time"] :]  # each sample's step
    mean = {name: float(np.sum(later[name].values * dt) / dt.sum()) for name in ("force_x", "force_z", "moment_y")}
    assert mean["force_z"] == pytest.approx(buoyancy, rel={"grid": 0.01, "sph": 0.05}[backend])
    assert abs(mean["force_x"]) < 0.01 * buoyancy
    assert abs(mean["moment_y"]) < 0.01 * buoyancy * (x1 - x0) / 2
    if backend == "grid":  # the grid's projection gives the hydrostatic pressure in every step
        np.testing.assert_allclose(later.force_z.values, buoyancy, rtol=0.01)
    assert np.all(later.force_y.values == 0) and np.all(later.moment_x.values == 0)
