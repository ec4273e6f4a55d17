"""Point probes in still water on both backends, sampled after every step: hydrostatic pressure,
no velocity, NaN in the air, in the CF timeSeries group "series" of the output file."""

import numpy as np
import pytest
import xarray as xr

from gridwaves.cli import main
import gridwaves.analysis  # noqa: F401  (registers ds.gridwaves)
from gridwaves.output.series import sample_at

G, RHO, LEVEL = 9.81, 1000.0, 0.2


@pytest.mark.parametrize("backend", ["grid", "sph"])
def test_still_water_probes(backend, tmp_path):
    out = tmp_path / f"still_{backend}.nc"
    probes = "[[1.0, 0.05], [2.5, 0.1], [2.5, 0.45]]"  # 15 cm and 10 cm deep, and one in the air
    assert main(["run", "swell_2d", "--backend", backend, "--device", "cpu", "--out", str(out), "--no-preview", "-q",
                 "--set", "wave=[]", "--set", "domain.cell_size=0.02", "--set", "time.duration=0.3",
                 "--set", "output.interval=0.1", "--set", 'output.fields=["eta", "velocity", "pressure"]',
                 "--set", f"output.probes={probes}"]) == 0  # fmt: skip
    fields = xr.open_dataset(out)
    ds = fields.gridwaves.series()
    steps = int(fields.steps.values[-1])
    assert ds.featureType == "timeSeries" and ds.sizes["time"] == steps + 1 and ds.sizes["probe"] == 3 and steps > 3
    np.testing.assert_allclose(ds.probe_z.values, [0.05, 0.1, 0.45])
    depth = LEVEL - ds.probe_z.values[:2]
    # each step's pressure, after the start-up of the first frame: SPH's varies from step to
    # step by about a tenth (its density solve), so the steps' mean is what is hydrostatic
    later = ds.sel(time=ds.time > ds.time[0] + np.timedelta64(100, "ms"))
    np.testing.assert_allclose(later.probe_pressure.values[:, :2].mean(axis=0), RHO * G * depth, rtol=0.02)
    assert np.abs(later[["probe_u", "probe_w"]].to_array().values[..., :2]).max() < 0.02  # at rest, m/s
    # in the air: no velocity; no pressure (the grid gives NaN there, SPH zero)
    assert np.isnan(ds.probe_u.values[:, 2]).all() and np.all(np.nan_to_num(ds.probe_pressure.values[:, 2]) == 0)


def test_sampling_is_linear_over_the_wet_centres():
    field = np.full((4, 1, 4), np.nan)
    field[:, 0, :2] = np.arange(4.0)[:, None] * 10.0 + np.arange(2.0)[None, :]  # 10 i + k, water in k = 0, 1
    points = np.array([[0.2, 0.0, 0.1], [0.25, 0.0, 0.15], [0.25, 0.0, 0.2], [0.25, 0.0, 0.38]])
    got = sample_at(field, points, 0.1, 2)
    # centres at 0.05 + 0.1 i: x = 0.2 lies half way between i = 1 and 2, z = 0.1 between k = 0 and 1
    np.testing.assert_allclose(got[:3], [15.5, 21.0, 21.0])  # on a centre; half way to a dry one: the wet one
    assert np.isnan(got[3])  # no wet centre around it


@pytest.mark.parametrize("probes, words", [
    ("[[1.0]]", "output.probes[0]: a 2D case takes probes as (x, z)"),
    ("[[7.0, 0.1]]", "output.probes[0]: probe [7.0, 0.1] is outside the domain"),
])  # fmt: skip
def test_bad_probes_are_bad_input(probes, words, capsys):
    assert main(["check", "swell_2d", "--set", f"output.probes={probes}"]) == 2
    assert words in capsys.readouterr().err
