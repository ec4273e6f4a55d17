"""A damaged checkpoint is refused with one message, never resumed from and never a traceback."""

from pathlib import Path

import numpy as np
import pytest

from gridwaves.case import load_case
from gridwaves.checkpoint import checkpoint_path, load_checkpoint
from gridwaves.cli import main
from gridwaves.errors import UserError
from gridwaves.synthetic import solitary_surface, write_run

CASE = Path(__file__).resolve().parents[2] / "cases" / "plunging_2d.toml"
SETS = ["time.duration=0.04", "output.interval=0.02"]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("ck") / "run.nc"
    case = load_case(CASE, SETS)
    write_run(out, case, solitary_surface(0.2, 0.08, 0.2, 1.3, 1.2), checkpoint=checkpoint_path(out),
              checkpoint_every=1)  # fmt: skip
    return checkpoint_path(out)


def resume(path, capsys):
    status = main(["run", str(CASE), *[a for s in SETS for a in ("--set", s)], "--device", "cpu", "--no-preview",
                   "--out", str(path.parent / "bad.nc"), "--resume", str(path), "--overwrite"])  # fmt: skip
    return status, capsys.readouterr().err


@pytest.mark.parametrize("cut", ["empty", "half", "all but the last byte"])
def test_a_truncated_or_empty_checkpoint_is_refused(checkpoint, tmp_path, capsys, cut):
    data = checkpoint.read_bytes()
    keep = {"empty": 0, "half": len(data) // 2, "all but the last byte": len(data) - 1}[cut]
    bad = tmp_path / "bad.checkpoint.npz"
    bad.write_bytes(data[:keep])
    (tmp_path / "bad.nc").write_bytes(b"")  # --resume wants the output file to exist
    status, err = resume(bad, capsys)
    assert status == 2, err
    assert f"--resume {bad}: " in err and ("damaged" in err or "empty" in err) and "Traceback" not in err


def test_every_bit_flip_is_refused_or_harmless(checkpoint, tmp_path):
    data = np.frombuffer(checkpoint.read_bytes(), dtype=np.uint8)
    whole = load_checkpoint(checkpoint)
    rng = np.random.default_rng(30)
    refused = 0
    for at in rng.choice(data.size, size=200, replace=False):
        flipped = data.copy()
        flipped[at] ^= np.uint8(1 << int(rng.integers(8)))
        bad = tmp_path / "flipped.npz"
        bad.write_bytes(flipped.tobytes())
        try:
            got = load_checkpoint(bad)
        except UserError:
            refused += 1
            continue
        # read anyway: then the flip hit a byte the zip does not use, and nothing changed
        assert got["meta"] == whole["meta"], at
        assert got["state"].keys() == whole["state"].keys()
        for k, v in whole["state"].items():
            np.testing.assert_array_equal(got["state"][k], v)
    assert refused > 150


def test_a_checkpoint_of_an_earlier_format_is_refused_with_its_format_named(checkpoint, tmp_path, capsys):
    import json

    with np.load(checkpoint) as data:
        arrays = {k: data[k] for k in data.files}
    meta = json.loads(bytes(arrays.pop("meta")).decode())
    meta["format"] = 4  # before the frames a failed write held were kept beside the state
    old = tmp_path / "old.checkpoint.npz"
    np.savez(old, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8), **arrays)
    (tmp_path / "bad.nc").write_bytes(b"")
    status, err = resume(old, capsys)
    assert status == 2 and "Traceback" not in err
    assert "checkpoint format 4 is not 5" in err and "without --resume" in err
