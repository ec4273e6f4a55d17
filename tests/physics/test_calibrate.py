"""gridwaves calibrate with real short runs of the 2D plunging breaker at 4 cm cells (CPU):
a crest height reached within its stated tolerance (3 mm, under a tenth of a cell), one
the forcing cannot raise the crest to refused at the bound that stops it, a crest speed no
water over d = 0.2 m reaches refused before any run, and, with the GPU list faked, each
candidate of a round run on a worker pinned to a GPU of its own.

The runs share one runs folder, so the later searches reuse the start value's run.
"""

import json
import re

import pytest
import xarray as xr

from gridwaves.analysis import measure_response, seconds
from gridwaves.case import load_case
from gridwaves.cli import main
from gridwaves.errors import EXIT_BAD_INPUT, EXIT_OK
from tests.conftest import CASES
from tests.unit.test_sweep_gpus import FAKE

COARSE = ["--set", "domain.cell_size=0.04"]
PLACE, TARGET, TOLERANCE = 1.5, 0.066, 0.003  # at H = 0.24 m (the case's) the crest passes x = 1.5 m 6 mm lower


def calibrate(tmp, *args):
    return main(["calibrate", str(CASES / "plunging_2d.toml"), *COARSE, "--workers", "1", "--device", "cpu",
                 "--runs", str(tmp / "runs"), *args])  # fmt: skip


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("calibrate")


def test_a_crest_height_at_a_place_is_reached_within_its_tolerance(tmp, capsys):
    out = tmp / "calibrated.toml"
    code = calibrate(tmp, "--target", f"crest_height={TARGET}+-{TOLERANCE}@x={PLACE}", "--out", str(out))
    assert code == EXIT_OK
    case = load_case(out)  # a case gridwaves run takes
    height = case.spec.wave[0].height
    assert height > 0.24  # a higher crest needs a stronger force
    assert case.spec.domain.cell_size == 0.04 and case.spec.time.duration == 3.0  # the case's, not the short runs'
    # the short run of the calibrated height, measured here again
    runs = [p for p in (tmp / "runs" / "members").glob("*.toml") if load_case(p).spec.wave[0].height == height]
    assert len(runs) == 1
    with xr.open_dataset(runs[0].with_suffix(".nc")) as ds:
        assert seconds(ds)[-1] < 1.5  # the short run stopped soon after the crest passed, not at the case's 3 s
        achieved = measure_response(ds, 0, at_x=PLACE).crest_height
    assert abs(achieved - TARGET) <= TOLERANCE
    trials = [json.loads(line) for line in (tmp / "runs" / "trials.jsonl").read_text().splitlines()]
    found = [r for r in trials if r["parameters"] == {"wave.0.height": height}]
    assert len(found) == 1 and found[0]["achieved"] == {f"crest_height={TARGET}+-{TOLERANCE}@x={PLACE}": achieved}
    assert found[0]["device"].startswith("cpu")
    printed = capsys.readouterr().out  # the achieved value beside the target, and the height found
    assert re.search(rf"wave 0 crest_height@x=1.5\s+{TARGET} m \+- {TOLERANCE}\s+{achieved:.4g} m\s+reached\n", printed)
    assert f"wave.0.height = {height:.6g} m (start: 0.24" in printed


def test_the_measures_a_member_recorded_are_those_of_its_file(tmp):
    """The search reads wave 0's measures from the member's record, measured as the run ended:
    they are what measuring its file gives (the first test's runs)."""
    from gridwaves.calibrate.runs import achieved_values
    from gridwaves.calibrate.targets import parse_targets

    record = next((tmp / "runs" / "members").glob("*.json"))
    output = record.with_suffix(".nc")
    case = load_case(record.with_suffix(".toml"))
    targets = parse_targets(["crest_height=0.1", "crest_speed=1.2", "break_x=2", "breaker=plunging",
                             f"crest_height=0.07@x={PLACE}"], case)  # fmt: skip
    recorded = json.loads(record.read_text())["response"]
    assert recorded["crest_height"] > 0.05  # the peak of a crest 0.24 m forced
    assert achieved_values(output, targets, recorded) == achieved_values(output, targets)


def test_a_crest_the_forcing_cannot_raise_is_refused_at_the_bound(tmp, capsys):
    code = calibrate(tmp, "--target", f"crest_height=0.2@x={PLACE}", "--out", str(tmp / "never.toml"))
    assert code == EXIT_BAD_INPUT
    assert not (tmp / "never.toml").exists()
    message = capsys.readouterr().err
    assert "Traceback" not in message
    assert re.search(r"out of reach at these settings: at the search's upper bound height = 0.36 m \(90 % of the "
                     r"room under the lid\) the run gives 0.0\d+ m \(target 0.2 m\)", message), message


def test_a_crest_faster_than_any_free_crest_is_refused_before_any_run(tmp, capsys):
    code = calibrate(tmp, "--target", "crest_speed=2.5", "--runs", str(tmp / "none"))
    assert code == EXIT_BAD_INPUT
    assert "no crest over d = 0.2 m travels faster than 1.87 m/s at these settings" in capsys.readouterr().err
    assert not (tmp / "none").exists()


def test_each_candidate_of_a_round_runs_on_a_worker_pinned_to_its_gpu(tmp, monkeypatch, capsys):
    monkeypatch.setattr("gridwaves.sweep.gpus.probe_gpus", lambda cache: FAKE)
    folder = tmp / "pinned"
    code = main(["calibrate", str(CASES / "plunging_2d.toml"), *COARSE, "--gpus", "0,1", "--target",
                 "breaker=plunging", "--runs", str(folder)])  # fmt: skip
    assert code == EXIT_BAD_INPUT  # the fake GPUs run nothing: the first failed run stops the search
    assert "no CUDA device" in capsys.readouterr().err
    records = [json.loads(p.read_text()) for p in (folder / "members").glob("*.json")]
    assert len(records) == 2  # the round's two candidates, one per worker
    assert {r["worker"]: r["cuda_visible_devices"] for r in records} == {"gpuGPU-fake-a": "GPU-fake-a",
                                                                        "gpuGPU-fake-b": "GPU-fake-b"}


def test_a_case_too_big_for_a_workers_gpu_is_refused_before_any_run(tmp, monkeypatch, capsys):
    monkeypatch.setattr("gridwaves.sweep.gpus.probe_gpus", lambda cache: FAKE)  # 4 MiB free each
    code = main(["calibrate", str(CASES / "plunging_2d.toml"), "--gpus", "all", "--target", "breaker=plunging",
                 "--runs", str(tmp / "big")])  # fmt: skip
    assert code == EXIT_BAD_INPUT
    message = capsys.readouterr().err
    assert re.search(r"needs about [\d.]+ MiB on GPU GPU-fake-\w \(Fake \w\), which has 4.0 MiB free", message), message
    assert not (tmp / "big").exists()  # refused before a cluster or a run
