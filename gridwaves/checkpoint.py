"""Checkpoints: the full solver state plus where the run and its output file stand.

A checkpoint is one ``.npz`` file, written to a temporary name and renamed over the
old one, so a crash while writing never leaves a broken checkpoint under the final
name. It holds the solver's ``state()`` arrays, the waves in use (live control may have
changed them), the driver's counters, the output writer's position, and the resolved
case as TOML, so that ``gridwaves run CASE --resume CHECKPOINT`` can check that it
continues the same run. Frames that the output's writer could not write yet (a failed
write: ``gridwaves.output.background``) are kept beside the state, as arrays, and the
resumed run writes them first.
"""

from __future__ import annotations

import dataclasses
import json
import os
import zipfile
import zlib
from pathlib import Path

import numpy as np

from . import __version__
from .errors import UserError
from .waves import Wave

# 5: the frames a failed write held, as arrays under frames/ (4: the writer keeps the series,
# the grid state its particle ids)
FORMAT = 5


def checkpoint_path(out_path):
    """Where a run writing ``out_path`` keeps its checkpoint: ``<stem>.checkpoint.npz`` beside it."""
    out = Path(out_path)
    return out.with_name(out.stem + ".checkpoint.npz")


def save_checkpoint(path, case, backend, solver, driver, writer_position, frames=None):
    """Write a checkpoint atomically.

    Args:
        path: the checkpoint file.
        case: the Case being run.
        backend: "grid" or "sph".
        solver: the solver (its ``state()`` and ``waves`` are saved).
        driver: JSON-ready dict of the time loop's own counters.
        writer_position: ``NetCDFWriter.position()``.
        frames: the arrays of the frames the outputs hold unwritten, ``"<output>/<frame>/<name>"``
            (``Simulation.held_arrays()``).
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
    arrays.update({f"frames/{k}": np.asarray(v) for k, v in (frames or {}).items()})
    meta["arrays"] = sorted(arrays)  # a damaged member name would otherwise drop an array unseen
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
    """Read a checkpoint; returns dict(meta=..., state=..., waves=[Wave, ...], frames=...), frames
    the arrays of the held frames as ``save_checkpoint`` took them."""
    path = Path(path)
    if not path.is_file():
        raise UserError(f"--resume {path}: no such checkpoint file")
    if path.stat().st_size == 0:
        raise UserError(f"--resume {path}: the checkpoint is empty (0 bytes); it cannot be resumed from")
    try:
        # every array is read whole here, so the zip's CRC-32 of each is checked: a
        # truncated or bit-flipped checkpoint fails now, not inside the solver
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(bytes(data["meta"]).decode())
            listed = meta.get("arrays") if isinstance(meta, dict) else None
            if listed is not None and sorted(k for k in data.files if k != "meta") != listed:
                raise ValueError("its arrays are not the ones it lists")
            state = {k.split("/", 1)[1]: data[k] for k in data.files if k.startswith("solver/")}
            frames = {k.split("/", 1)[1]: data[k] for k in data.files if k.startswith("frames/")}
        if not isinstance(meta, dict):
            raise ValueError("its metadata is not a table")
        if meta.get("format") != FORMAT:
            raise UserError(f"--resume {path}: checkpoint format {meta.get('format')!r} is not {FORMAT} (another "
                            "gridwaves version wrote it); resume with that version, or run the case again "
                            "without --resume")  # fmt: skip
        waves = [Wave(**{**w, "origin": tuple(w["origin"]), "crest_profile": _points(w["crest_profile"]),
                         "curves": {k: _points(v) for k, v in w["curves"].items()}})
                 for w in meta["waves"]]  # fmt: skip
        for key, kind in (("case", str), ("backend", str), ("driver", dict), ("writer", dict)):
            if not isinstance(meta[key], kind):
                raise ValueError(f"its {key} is not a {kind.__name__}")
    except (OSError, ValueError, KeyError, TypeError, AttributeError, EOFError, zipfile.BadZipFile, zlib.error) as exc:
        raise UserError(f"--resume {path}: damaged or not a gridwaves checkpoint ({type(exc).__name__}: {exc}); "
                        "resume from an intact one, or run the case again without --resume") from None  # fmt: skip
    state = {k: (v.item() if v.ndim == 0 else v) for k, v in state.items()}
    return {"meta": meta, "state": state, "waves": waves, "frames": frames}


def _points(value):
    return None if value is None else tuple(tuple(p) for p in value)
