"""A sweep's GPUs: --gpus, one pinned worker per GPU, the placement in the summary, and
members too big for a GPU refused before they start. The machine's GPU list is faked.

The fake GPUs have ids that no machine has (CUDA_VISIBLE_DEVICES accepts GPU UUIDs and
hides every device when an entry matches none), so a member pinned to one finds no CUDA
device, on any machine: proof that the pin reached Warp inside the member's process.
"""

import re

import pytest
import xarray as xr

from gridwaves.errors import UserError
from gridwaves.solvers import estimate_memory
from gridwaves.sweep import gpus as G
from gridwaves.sweep import runner
from gridwaves.sweep import status as S
from gridwaves.sweep.spec import load_sweep
from tests.conftest import CASES

MIB = 2**20
FAKE = [G.Gpu("GPU-fake-a", "Fake A", 4 * MIB), G.Gpu("GPU-fake-b", "Fake B", 4 * MIB),
        G.Gpu("GPU-fake-c", "Fake C", 4 * MIB)]  # fmt: skip

# at cell 0.04 m the grid solver needs about 0.7 MiB, at 0.01 m about 11 MiB (more than a fake GPU has)
SWEEP = f"""case = "{(CASES / 'plunging_2d.toml').as_posix()}"
device = "cuda"
[set]
"time.duration" = 0.2
"output.fields" = ["eta"]
[[axis]]
key = "domain.cell_size"
values = [0.04, 0.01]
[[axis]]
key = "wave.0.height"
values = [0.12, 0.24]
"""


@pytest.mark.parametrize("choice, ids", [
    ("all", ["GPU-fake-a", "GPU-fake-b", "GPU-fake-c"]),
    ("2", ["GPU-fake-a", "GPU-fake-b"]),
    ("2,0", ["GPU-fake-c", "GPU-fake-a"]),
    ("1,", ["GPU-fake-b"]),
])  # fmt: skip
def test_gpus_choice(choice, ids):
    assert [g.id for g in G.select_gpus(choice, FAKE)] == ids


@pytest.mark.parametrize("choice, words", [
    ("4", "a count from 1 to 3"),
    ("0", "a count from 1 to 3"),
    ("some", "expected all, a count"),
    ("0,3", "there is no GPU 3 (this machine has 3 GPUs, numbered 0 to 2)"),
    ("1,1", "a GPU is listed twice"),
    ("0,x", "device numbers separated by commas"),
])  # fmt: skip
def test_bad_gpus_choice_names_what_to_give(choice, words):
    with pytest.raises(UserError, match=f"--gpus {re.escape(choice)}: .*{re.escape(words)}"):
        G.select_gpus(choice, FAKE)


def test_gpus_on_a_machine_without_any():
    with pytest.raises(UserError, match="Warp finds no CUDA device"):
        G.select_gpus("all", [])


def test_each_worker_its_own_gpu_and_extra_workers_dealt_in_turn():
    pins = G.pin_workers(FAKE[:2], 2)
    assert {name: g.id for name, g in pins.items()} == {"gpuGPU-fake-a": "GPU-fake-a", "gpuGPU-fake-b": "GPU-fake-b"}
    pins = G.pin_workers(FAKE[:2], 5)
    ids = [g.id for g in pins.values()]
    assert ids.count("GPU-fake-a") == 3 and ids.count("GPU-fake-b") == 2
    assert len(set(pins)) == 5  # workers sharing a GPU keep names of their own
    assert [g.id for g in G.pin_workers(FAKE, 2).values()] == ["GPU-fake-a", "GPU-fake-b"]  # --workers 2


def test_refusal_counts_the_workers_sharing_a_gpu(tmp_path):
    path = tmp_path / "one.toml"
    path.write_text(SWEEP.replace("[0.04, 0.01]", "[0.02]"))  # about 2.7 MiB
    member = load_sweep(path).members[0]
    assert G.refusal(member, G.pin_workers(FAKE[:1], 1)) is None
    why = G.refusal(member, G.pin_workers(FAKE[:1], 2))  # two workers share its 4 MiB
    assert why is not None and "on GPU GPU-fake-a (Fake A) shared by 2 workers" in why


def test_sweep_pins_each_worker_records_its_gpu_and_refuses_too_big_members(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "probe_gpus", lambda cache: FAKE)
    path = tmp_path / "gpus.toml"
    path.write_text(SWEEP)
    lines = []
    summary = runner.run_sweep(path, gpus="0,1", out=tmp_path / "out", echo=lines.append)
    assert "running on a local cluster of 2 workers on 2 GPUs" in lines
    refused = [line for line in lines if line.startswith("refused before it started")]
    assert len(refused) == 2 and all("domain.cell_size=0.01" in line for line in refused)
    with xr.open_dataset(summary) as ds:
        coarse, fine = ds.sel({"domain.cell_size": 0.04}), ds.sel({"domain.cell_size": 0.01})
        # each refused member's own estimate (the stored height follows its wave's height)
        needed = {m.parameters["wave.0.height"]: estimate_memory(m.case, "grid") / MIB
                  for m in load_sweep(path).members if m.parameters["domain.cell_size"] == 0.01}  # fmt: skip
        for height in fine["wave.0.height"].values:  # the backend's estimate, and what the GPU had
            reason = str(fine.reason.sel({"wave.0.height": height}).values)
            assert re.search(r"needs about ([\d.]+) MiB on GPU GPU-fake-", reason)
            assert float(re.search(r"needs about ([\d.]+) MiB", reason)[1]) == pytest.approx(needed[height], abs=0.05)
            assert "which has 4.0 MiB free" in reason
        assert (fine.gpu.values == "").all() and (fine.worker.values == "").all()  # never started
        pins = {"gpuGPU-fake-a": "GPU-fake-a", "gpuGPU-fake-b": "GPU-fake-b"}
        for gpu, worker, reason in zip(coarse.gpu.values.ravel(), coarse.worker.values.ravel(),
                                       coarse.reason.values.ravel()):  # fmt: skip
            assert pins[worker] == gpu  # the member's own process saw its worker's GPU
            assert "no CUDA device" in reason  # and Warp there saw no other
        assert (ds.status.values == S.FAILED).all()
    for record in map(S.read_record, (tmp_path / "out" / "members").glob("*.json")):
        if record.get("worker"):  # the members that ran compiled into their worker's own kernel cache
            assert record["warp_cache"] == str(runner.worker_cache_dir(record["worker"]))


@pytest.mark.parametrize("device, kw, words", [
    ("cuda", {"scheduler": "tcp://127.0.0.1:8786"}, "with --scheduler each worker uses the GPU in its own"),
    ("cpu", {}, 'says device = "cpu"'),
])  # fmt: skip
def test_gpus_where_they_do_not_apply(tmp_path, monkeypatch, device, kw, words):
    monkeypatch.setattr(runner, "probe_gpus", lambda cache: FAKE)
    path = tmp_path / "gpus.toml"
    path.write_text(SWEEP.replace('device = "cuda"', f'device = "{device}"'))
    with pytest.raises(UserError, match=re.escape(words)):
        runner.run_sweep(path, gpus="all", out=tmp_path / "out", echo=lambda line: None, **kw)
    assert not (tmp_path / "out").exists()  # refused before anything was written


def test_sweep_workers_of_a_host_connect_one_per_gpu_each_pinned():
    import os
    import platform

    from distributed import Client, LocalCluster

    host = platform.node()
    scheduler = LocalCluster(n_workers=0, processes=False, protocol="tcp://", dashboard_address=None)
    with scheduler as cluster, Client(cluster) as client:
        procs = G.start_pinned_workers(cluster.scheduler_address, G.pin_workers(FAKE[:2], 2))
        try:
            client.wait_for_workers(2, timeout=120)
            seen = client.run(lambda: os.environ.get("CUDA_VISIBLE_DEVICES"))  # in each worker's own process
            names = {address: w["name"] for address, w in client.scheduler_info()["workers"].items()}
        finally:
            for p in procs:
                p.terminate()
            for p in procs:
                p.wait(timeout=60)
    assert {names[address]: gpu for address, gpu in seen.items()} == {
        f"{host}-gpuGPU-fake-a": "GPU-fake-a", f"{host}-gpuGPU-fake-b": "GPU-fake-b"}
