"""``gridwaves bench --case``: a real scene's steps timed from a start time, on the CPU with a
coarse 2D case; and the bench's input errors."""

import json

import pytest

from gridwaves.cli import main
from gridwaves.scene_bench import default_start
from tests.conftest import CASES, case_with


def test_case_bench_times_steps_from_the_start_it_was_given(tmp_path, capsys):
    out = tmp_path / "plunging.json"
    status = main(["bench", "--case", str(CASES / "plunging_2d.toml"), "--set", "domain.cell_size=0.04",
                   "--from", "0.05", "--steps", "3", "--device", "cpu", "--json", str(out)])  # fmt: skip
    assert status == 0
    r = json.loads(out.read_text())
    assert r["backend"] == "grid" and r["case"] == "plunging_2d" and r["steps"] == 3
    assert r["cell_size_m"] == 0.04 and r["set"] == ["domain.cell_size=0.04"]
    assert r["start_s"] == 0.05 and r["start_from"] == "--from"
    assert r["timed_from_s"] == pytest.approx(0.05)
    assert r["warmup_steps"] >= 3
    assert 0 < r["dt_min_s"] <= r["dt_mean_s"] <= r["dt_max_s"] <= 0.005  # the case's max_dt
    assert r["timed_to_s"] - r["timed_from_s"] == pytest.approx(3 * r["dt_mean_s"])
    assert r["steps_per_simulated_s"] == pytest.approx(1.0 / r["dt_mean_s"])
    # wall per simulated second: the timed steps' mean wall time over their mean dt
    assert r["wall_s_per_simulated_s"] == pytest.approx(r["ms_per_step_mean"] / 1e3 / r["dt_mean_s"])
    assert r["ms_per_step"] > 0 and r["particles"] > 0
    assert "steps per simulated second" in capsys.readouterr().out


def test_default_start_is_the_first_breaking_time_else_half_the_duration():
    # x_break 2.5 m, x_shoal 0.5 m, c = 0.002 m / 0.001 s = 2 m/s, starting at t = 0
    start, why = default_start(case_with("plunging_2d.toml"))
    assert start == pytest.approx(1.0) and "breaking" in why
    start, why = default_start(case_with("swell_2d.toml"))  # a swell that never breaks, 4 s
    assert start == pytest.approx(2.0) and "half the duration" in why


@pytest.mark.parametrize(
    "args, message",
    [
        (["--profile"], "--device cuda"),
        (["--from", "0.5"], "only with --case"),
        (["--case", str(CASES / "plunging_2d.toml"), "--from", "5.0"], "before the case's duration, 3 s"),
        (["--steps", "0"], "--steps 0"),
        (["--backend", "sph", "--set", "time.cfl=0.5"], "with --case"),
    ],
)
def test_bench_input_errors_exit_2_with_a_message(args, message, tmp_path, capsys):
    status = main(["bench", "--device", "cpu", "--json", str(tmp_path / "b.json"), *args])
    assert status == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "b.json").exists()


def test_flat_water_bench_reports_phases_and_a_warmed_frame(tmp_path):
    out = tmp_path / "grid.json"
    status = main(["bench", "--backend", "grid", "--dim", "2", "--size", "16", "--steps", "2", "--device", "cpu",
                   "--json", str(out)])  # fmt: skip
    assert status == 0
    r = json.loads(out.read_text())
    assert set(r["phases_ms"]) >= {"sort", "transfer", "pressure", "output", "output_file", "output_writer"}
    # a frame in the file costs its arrays and more
    assert r["phases_ms"]["output_file"] > r["phases_ms"]["output"]
    assert all(v > 0 for v in r["phases_ms"].values())
    assert r["ms_per_step"] > 0 and "profile" not in r  # per-kernel times only with --profile
