"""A four-member sweep of the grid backend on a local dask cluster of two CPU workers.

Two members are ordinary (H 0.12 and 0.24 m, lambda_z 32.5); two have lambda_z = 5000 with
output.max_speed = 5 m/s, which at cell_size 0.04 m blows up within a few dozen steps. The
sweep must finish, record those two as unstable with the solver's cause, and on a second
run compute nothing again, except a member whose file no longer reaches the duration.
"""

import urllib.request

import pandas as pd
import pytest
import xarray as xr

from gridwaves.charts.stability import chart_stability
from gridwaves.synthetic import write_run
from gridwaves.sweep import run_sweep
from tests.conftest import CASES, case_with

DURATION = 0.3
SWEEP = f"""# four members: two ordinary, two that blow up
case = "{(CASES / 'plunging_2d.toml').as_posix()}"
device = "cpu"

[set]
"domain.cell_size" = 0.04
"time.duration" = {DURATION}
"output.interval" = 0.1
"output.fields" = ["eta"]
"output.gauges" = []
"output.max_speed" = 5.0

[[axis]]
key = "wave.0.height"
values = [0.12, 0.24]

[[axis]]
key = "wave.0.lambda_z"
values = [32.5, 5000.0]
"""


def mtimes(folder):
    return {p.name: p.stat().st_mtime_ns for p in sorted((folder / "members").glob("*.nc"))}


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    path = d / "tiny.toml"
    path.write_text(SWEEP)
    lines, dashboard = [], {}

    def echo(line):
        lines.append(line)
        if line.startswith("dask dashboard: "):  # while the cluster runs, its dashboard answers
            with urllib.request.urlopen(line.split(": ", 1)[1], timeout=10) as reply:
                dashboard["status"] = reply.status

    summary = run_sweep(path, workers=2, out=d / "out", echo=echo)
    assert dashboard == {"status": 200}
    return path, d / "out", summary, lines


def test_sweep_completes_and_records_the_unstable_members(swept):
    _, out, summary, lines = swept
    assert "running on a local cluster of 2 CPU workers" in lines
    with xr.open_dataset(summary) as ds:
        assert dict(ds.sizes) == {"wave.0.height": 2, "wave.0.lambda_z": 2, "backend": 1}
        grid = ds.sel(backend="grid")
        calm, wild = grid.sel({"wave.0.lambda_z": 32.5}), grid.sel({"wave.0.lambda_z": 5000.0})
        assert list(calm.status.values) == ["completed", "completed"]
        assert list(wild.status.values) == ["unstable", "unstable"]
        for reason in wild.reason.values:
            assert "above output.max_speed = 5.0 m/s" in reason
        assert ((wild.unstable_time > 0) & (wild.unstable_time < DURATION)).all()
        assert list(calm.simulated_time.values) == pytest.approx([DURATION, DURATION])
        assert (calm.wall_per_simulated_second > 0).all()
        files = [out / f for f in grid.file.values.ravel()]
    for f in files:  # every member wrote its own ordinary output file
        with xr.open_dataset(f) as member:
            assert member.attrs["backend"] == "grid" and "eta" in member
    progress = [line.split()[1] for line in lines if line.startswith("[")]  # "[n/4] status member ..."
    assert sorted(progress) == ["completed", "completed", "unstable", "unstable"]
    assert lines[-1].startswith("sweep tiny: 2 completed, 2 unstable; wrote")


def test_second_run_computes_nothing(swept):
    path, out, _, _ = swept
    before = mtimes(out)
    lines = []
    run_sweep(path, workers=2, out=out, echo=lines.append)
    assert "4 finished before, 0 to run" in lines[0]
    assert not any(line.startswith("running on") for line in lines)  # no cluster was even started
    assert mtimes(out) == before


def test_member_whose_file_stops_short_runs_again_alone(swept):
    path, out, summary, _ = swept
    with xr.open_dataset(summary) as ds:
        victim = out / str(ds.file.sel({"wave.0.height": 0.24, "wave.0.lambda_z": 32.5, "backend": "grid"}).item())
    # replace it by a file that stops at half the duration, as a run killed midway leaves
    short = case_with("plunging_2d.toml", "domain.cell_size=0.04", f"time.duration={DURATION / 2}",
                      "output.interval=0.05", 'output.fields=["eta"]', "output.gauges=[]")  # fmt: skip
    write_run(victim, short, lambda t, x, y, z: z - 0.2 + 0.0 * x)
    before = mtimes(out)
    lines = []
    run_sweep(path, workers=2, out=out, echo=lines.append)
    assert "3 finished before, 1 to run" in lines[0]
    after = mtimes(out)
    assert [name for name in after if after[name] != before[name]] == [victim.name]
    with xr.open_dataset(summary) as ds:
        assert (ds.status.sel({"wave.0.lambda_z": 32.5}) == "completed").all()
        assert float(ds.simulated_time.sel({"wave.0.height": 0.24, "wave.0.lambda_z": 32.5}).item()) == pytest.approx(
            DURATION)


def test_stability_chart_of_the_sweep(swept):
    _, out, _, _ = swept
    png = chart_stability(out)
    assert png == out / "stability.png" and png.stat().st_size > 10_000
    table = pd.read_csv(out / "stability.csv")
    outcome = {(r["wave.0.height"], r["wave.0.lambda_z"]): r["outcome"] for _, r in table.iterrows()}
    assert outcome == {(0.12, 32.5): "swell", (0.24, 32.5): "swell", (0.12, 5000.0): "unstable",
                       (0.24, 5000.0): "unstable"}  # fmt: skip

