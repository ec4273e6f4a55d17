"""Runs a case on a backend: the one time loop shared by every solver."""

from __future__ import annotations

from .errors import NotAvailable


def run_case(case, backend, device=None, out_path=None):
    raise NotAvailable(f"gridwaves run: the {backend} backend is not there yet; "
                       "`gridwaves check` and `gridwaves forces` work on this case")
