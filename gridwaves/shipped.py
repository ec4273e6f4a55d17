"""The case files and postprocess scripts that ship with gridwaves, found by name.

A wheel carries them inside the package (``gridwaves/cases``, ``gridwaves/postprocess``,
copied there by setup.py at build time); a source checkout or an editable install has
them at the top of the repository. ``gridwaves run plunging_2d`` and
``gridwaves sweep plunging_resolution`` and ``gridwaves postprocess eta_xt FILE.nc`` look
them up here.
"""

from __future__ import annotations

from pathlib import Path

from .errors import UserError

_PACKAGE = Path(__file__).resolve().parent
KINDS = {"cases": ".toml", "cases/sweeps": ".toml", "postprocess": ".py"}


def shipped_folder(kind):
    """The folder of the shipped ``kind`` ("cases", "cases/sweeps" or "postprocess"), or None when absent."""
    for folder in (_PACKAGE / kind, _PACKAGE.parent / kind):  # installed wheel, then checkout
        if folder.is_dir():
            return folder
    return None


def shipped_names(kind):
    """The names (file stems) of the shipped files of ``kind``, sorted."""
    folder = shipped_folder(kind)
    return sorted(p.stem for p in folder.glob("*" + KINDS[kind])) if folder else []


def shipped_file(kind, name):
    """The shipped file of ``kind`` called ``name`` (with or without its suffix), or None."""
    folder = shipped_folder(kind)
    if folder is None or Path(name).name != name:  # a path with folders is never a bare name
        return None
    path = folder / (name if name.endswith(KINDS[kind]) else name + KINDS[kind])
    return path if path.is_file() else None


def find_postprocess(name):
    """The shipped postprocess script ``name``; a ``UserError`` listing the scripts when there is none."""
    path = shipped_file("postprocess", name)
    if path is None:
        names = ", ".join(shipped_names("postprocess"))
        raise UserError(f"postprocess script {name!r} not found; shipped scripts: {names}")
    return path
