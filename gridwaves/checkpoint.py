"""Checkpoints: the full solver state plus where the run and its output file stand.

A checkpoint is one ``.npz`` file, written to a temporary name and renamed over the
old one, so a crash while writing never leaves a broken checkpoint under the final
name. It holds the solver's ``state()`` arrays, the waves in use (live control may have
changed them), the driver's counters, the output writer's position, and the resolved
case as TOML, so that ``gridwaves run CASE --resume CHECKPOINT`` can check that it
continues the same run.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np

from . import __version__
from .errors import UserError
from .waves import Wave

FORMAT = 3


def checkpoint_path(out_path):
    """Where a run writing ``out_path`` keeps its checkpoint: ``<stem>.checkpoint.npz`` beside it."""
    out = Path(out_path)
    return out.with_name(out.stem + ".checkpoint.npz")


def save_checkpoint(path, case, backend, solver, driver, writer_position):
    """Write a checkpoint atomically.

    Args:
        path: the checkpoint file.
        case: the Case being run.
        backend: "grid" or "sph".
        solver: the solver (its ``state()`` and ``waves`` are saved).
        driver: JSON-ready dict of the time loop's own counters.
        writer_position: ``NetCDFWriter.position()``.
    """
    path = Path(path)
    meta = {
        "format": FORMAT,
        "gridwaves": __version__,
        "backend": backend,
        "case": case.to_toml(),
        "driver": driver,
        "writer": writer_position,
        "waves": [dataclasses.asdict(w) for w in solver.waves],
    }
    arrays = {f"solver/{k}": np.asarray(v) for k, v in solver.state().items()}
    tmp = path.with_name(path.name + ".tmp")
    try:
        with open(tmp, "wb") as f:
            np.savez(f, meta=np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8), **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise UserError(f"cannot write checkpoint {path}: {exc.strerror or exc}") from None


def load_checkpoint(path):
    """Read a checkpoint; returns dict(meta=..., state=..., waves=[Wave, ...])."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"--resume {path}: no such checkpoint file")
    try:
        with np.load(path) as data:
            meta = json.loads(bytes(data["meta"]).decode())
            state = {k.split("/", 1)[1]: data[k] for k in data.files if k.startswith("solver/")}
    except (OSError, ValueError, KeyError, json.JSONDecodeError) as exc:
        raise UserError(f"--resume {path}: not a gridwaves checkpoint ({exc})") from None
    if meta.get("format") != FORMAT:
        raise UserError(f"--resume {path}: checkpoint format {meta.get('format')} is not {FORMAT}")
    waves = [Wave(**{**w, "origin": tuple(w["origin"]), "crest_profile": _points(w["crest_profile"]),
                     "curves": {k: _points(v) for k, v in w["curves"].items()}}) for w in meta["waves"]]  # fmt: skip
    state = {k: (v.item() if v.ndim == 0 else v) for k, v in state.items()}
    return {"meta": meta, "state": state, "waves": waves}


def _points(value):
    return None if value is None else tuple(tuple(p) for p in value)
