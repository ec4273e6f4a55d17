"""The response sweep, tiny: the plunging case forced slower and faster than its water, grid backend
on a local dask cluster of one CPU worker, 4 cm cells, 1.5 s.

Physics it asserts, from the members' own output: a forcing at F = 0.57 (0.8 m/s, slower
than any free crest) holds its hump, which travels with it and overturns under it; a
forcing at F = 2.86 (4 m/s) outruns the water and leaves a low hump, far slower than the
forcing and no faster than a free crest over 0.2 m (about 2 m/s). The summary's response
variables are the members' ``measure_response``, and the chart draws them.
"""

import pandas as pd
import pytest
import xarray as xr

from gridwaves.analysis.response import measure_response
from gridwaves.charts.response import chart_response
from gridwaves.sweep import run_sweep
from tests.conftest import CASES

SWEEP = f"""# the response sweep's shape at a test's size
case = "{(CASES / 'plunging_2d.toml').as_posix()}"
device = "cpu"

[set]
"domain.cell_size" = 0.04
"time.duration" = 1.5
"output.interval" = 0.1
"output.fields" = ["eta"]
"output.gauges" = []

[[axis]]
key = "wave.0.omega"
values = [0.0008, 0.004]
"""


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    d = tmp_path_factory.mktemp("response_sweep")
    (d / "tiny.toml").write_text(SWEEP)
    summary = run_sweep(d / "tiny.toml", workers=1, out=d / "out", echo=lambda line: None)
    with xr.open_dataset(summary) as ds:
        return d / "out", ds.load()


def test_summary_holds_each_members_response(swept):
    out, ds = swept
    for omega in (0.0008, 0.004):
        cell = ds.sel({"wave.0.omega": omega, "backend": "grid"})
        with xr.open_dataset(out / str(cell.file.values)) as member:
            truth = measure_response(member)
        assert str(cell.breaker_type.values) == truth.breaker_type
        for name in ("crest_speed", "crest_height", "overturned_extent"):
            assert float(cell[name]) == pytest.approx(getattr(truth, name)), name


def test_slow_forcing_holds_its_hump_and_fast_forcing_leaves_a_slow_low_one(swept):
    _, ds = swept
    slow = ds.sel({"wave.0.omega": 0.0008, "backend": "grid"})
    fast = ds.sel({"wave.0.omega": 0.004, "backend": "grid"})
    assert float(slow.crest_speed) == pytest.approx(0.8, rel=0.15)  # travels with its forcing
    assert str(slow.breaker_type.values) in ("plunging", "spilling")
    assert 0.5 < float(slow.break_x) < 2.5  # under the forcing crest, before x_break
    assert float(fast.crest_speed) < 2.0  # no free crest over 0.2 m is faster than about 2 m/s: half the forcing
    assert float(fast.crest_height) < 0.25 * float(slow.crest_height)
    assert str(fast.breaker_type.values) == "none" and float(fast.overturned_extent) == 0.0


def test_chart_draws_the_maps(swept):
    out, _ = swept
    png = chart_response(out)
    table = pd.read_csv(out / "response.csv")
    assert png.stat().st_size > 10_000 and list(table["froude"].round(2)) == [0.57, 2.86]
