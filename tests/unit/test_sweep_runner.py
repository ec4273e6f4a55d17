"""The sweep runner's edges: user errors before anything runs, and members that go wrong in their process."""

import socket

import pytest

from gridwaves.errors import UserError
from gridwaves.sweep import runner
from gridwaves.sweep import status as S
from gridwaves.sweep.spec import load_sweep
from gridwaves.sweep.summary import member_paths
from tests.conftest import CASES

SWEEP = f"""case = "{(CASES / 'plunging_2d.toml').as_posix()}"
device = "cpu"
[set]
"domain.cell_size" = 0.04
"time.duration" = 0.2
"output.fields" = ["eta"]
[[axis]]
key = "wave.0.height"
values = [0.12]
"""


@pytest.fixture
def sweep(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text(SWEEP)
    return path


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_a_user_error(sweep, tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "CONNECT_TIMEOUT_S", 1)
    address = f"tcp://127.0.0.1:{free_port()}"
    with pytest.raises(UserError) as info:
        runner.run_sweep(sweep, scheduler=address, out=tmp_path / "out", echo=lambda line: None)
    assert f"--scheduler {address}: cannot reach a dask scheduler" in str(info.value)
    assert "dask scheduler" in str(info.value)
    assert not (tmp_path / "out").exists()  # reported before anything was written


@pytest.mark.parametrize("kw, words", [
    ({"workers": 2, "scheduler": "tcp://127.0.0.1:8786"}, "give one or the other"),
    ({"workers": 0}, "--workers 0: must be at least 1"),
])  # fmt: skip
def test_bad_worker_options(sweep, tmp_path, kw, words):
    with pytest.raises(UserError, match=words):
        runner.run_sweep(sweep, out=tmp_path / "out", echo=lambda line: None, **kw)
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_out_that_is_a_file(sweep, tmp_path):
    (tmp_path / "taken").write_text("")
    with pytest.raises(UserError, match="exists and is not a folder"):
        runner.run_sweep(sweep, out=tmp_path / "taken", echo=lambda line: None)


def task_for(sweep, tmp_path, **changes):
    spec = load_sweep(sweep)
    m = spec.members[0]
    files = member_paths(tmp_path, m)
    files["case"].parent.mkdir(parents=True, exist_ok=True)
    files["case"].write_text(m.case.to_toml())
    task = {"id": m.id, "backend": m.backend, "device": "cpu", "timeout": None, "gpu_of_worker": None,
            "parameters": m.parameters, "duration": m.case.spec.time.duration, "command": "test",
            **{k: str(v) for k, v in files.items()}}  # fmt: skip
    task.update(changes)
    return task, files


def test_member_past_its_timeout_is_failed_and_says_why(sweep, tmp_path):
    # 0.5 s is less than the member process needs to import Warp, let alone run
    task, files = task_for(sweep, tmp_path, timeout=0.5)
    record = runner.execute_member(task)
    assert record["status"] == S.FAILED
    assert record["reason"] == "ran past the sweep's timeout of 0.5 s and was stopped"
    assert S.read_record(files["record"]) == record


def test_member_process_that_dies_without_a_record_is_failed_with_its_log(sweep, tmp_path):
    task, files = task_for(sweep, tmp_path, backend="vof")  # the member's argument parser refuses it
    record = runner.execute_member(task)
    assert record["status"] == S.FAILED
    assert "exited with status 2 without a record" in record["reason"]
    assert "invalid choice: 'vof'" in record["reason"]  # the end of its log


def test_member_case_not_on_the_worker_is_failed(sweep, tmp_path):
    task, files = task_for(sweep, tmp_path)
    files["case"].unlink()
    record = runner.execute_member(task)
    assert record["status"] == S.FAILED and "is not visible on worker" in record["reason"]
    assert "filesystem the workers share" in record["reason"]


def test_worker_cache_dirs_are_per_worker(monkeypatch, tmp_path):
    monkeypatch.setenv("WARP_CACHE_PATH", str(tmp_path))
    a, b = runner.worker_cache_dir("0"), runner.worker_cache_dir("tcp://10.0.0.1:4567")
    assert a != b and a.parent == b.parent == tmp_path / "sweep-workers"
    assert "/" not in b.name and ":" not in b.name
    monkeypatch.delenv("WARP_CACHE_PATH")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert runner.worker_cache_dir("0").parent == tmp_path / "xdg" / "gridwaves" / "sweep-workers"


def test_command_functions_pass_their_arguments_on(sweep, tmp_path):
    from argparse import Namespace

    from gridwaves.charts import draw_chart
    from gridwaves.sweep.commands import main_sweep

    with pytest.raises(UserError, match="--workers 0: must be at least 1"):
        main_sweep(Namespace(sweep=str(sweep), scheduler=None, workers=0, out=str(tmp_path / "out"), overrides=[],
                             gpus=None))
    with pytest.raises(UserError, match="--gpus all picks this machine's GPUs"):
        main_sweep(Namespace(sweep=str(sweep), scheduler="tcp://127.0.0.1:8786", workers=None,
                             out=str(tmp_path / "out"), overrides=[], gpus="all"))
    with pytest.raises(UserError, match="sweep folder .*nowhere not found"):
        draw_chart("stability", str(tmp_path / "nowhere"))
    with pytest.raises(UserError, match="has no summary.nc"):
        draw_chart("speed-accuracy", str(tmp_path))
