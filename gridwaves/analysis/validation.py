"""Measured data to validate against, kept in the package so that tests and scripts
need nothing outside it.

``MARTIN_MOYCE_1952``: the surge front of a collapsing water column,

    J. C. Martin and W. J. Moyce, "An experimental study of the collapse of liquid
    columns on a rigid horizontal plane", Phil. Trans. R. Soc. Lond. A 244 (1952)
    312-324, Table 2: column of square base a = 2.25 in (0.05715 m) and height
    n^2 a with n^2 = 2, released at t = 0.

Z = x_front / a, x measured from the column's back wall (Z = 1 at release), against
T = n t sqrt(g / a). The numbers scale to any column size a, so a simulation with a
larger column compares in (T, Z). The gate of the experiment takes a little time to
open, so an instantaneous release runs ahead of it: ``martin_moyce_errors`` reads the
simulation at T - GATE_SHIFT, as studies that validate against the table do.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import UserError
from .dataset import SECONDS

MARTIN_MOYCE_1952 = {
    "citation": (
        "J. C. Martin and W. J. Moyce (1952), An experimental study of the collapse of liquid columns on a "
        "rigid horizontal plane, Phil. Trans. R. Soc. Lond. A 244, 312-324, Table 2"
    ),
    "n2": 2.0,
    "a": 0.05715,  # m
    "T": (0.41, 0.84, 1.19, 1.43, 1.63, 1.83, 1.98, 2.20, 2.32, 2.51, 2.65, 2.83, 2.98, 3.11, 3.33),
    "Z": (1.11, 1.22, 1.44, 1.67, 1.89, 2.11, 2.33, 2.56, 2.78, 3.00, 3.22, 3.44, 3.67, 3.89, 4.11),
}


# the experiment's clock starts early, as its gate took time to open (in T)
GATE_SHIFT = 0.175
# the part of Table 2 a run is held to: after the release, before the surge nears a far wall
VALIDATED_T = (0.5, 3.0)


def martin_moyce_errors(T, Z, t_range=VALIDATED_T):
    """A simulated front against Martin & Moyce's Table 2, read at T - GATE_SHIFT.

    Args:
        T, Z: the simulated front in Martin & Moyce's variables (``nondimensional_front``),
            T increasing.
        t_range: the (first, last) T of the table to compare at.

    Returns:
        (T_exp, error): the table's T in ``t_range`` and Z_sim / Z_exp - 1 there (a
        fraction), NaN where the run does not reach T_exp - GATE_SHIFT.
    """
    T, Z = np.asarray(T, dtype=float), np.asarray(Z, dtype=float)
    ok = np.isfinite(T) & np.isfinite(Z)
    T, Z = T[ok], Z[ok]
    T_exp, Z_exp = np.array(MARTIN_MOYCE_1952["T"]), np.array(MARTIN_MOYCE_1952["Z"])
    sel = (T_exp >= t_range[0]) & (T_exp <= t_range[1])
    need = T_exp[sel] - GATE_SHIFT
    error = np.full(need.shape, np.nan)
    if T.size >= 2:
        covered = (need >= T[0]) & (need <= T[-1])
        error[covered] = np.interp(need[covered], T, Z) / Z_exp[sel][covered] - 1.0
    return T_exp[sel], error


def column_scales(case):
    """Back wall x0 (m), base a (m) and n = sqrt(height / a) of the case's first water column."""
    if not case.spec.column:
        raise UserError("the case has no [[column]] of water: it is not a dam break")
    box = case.spec.column[0]
    a = box.max[0] - box.min[0]
    height = box.max[-1] - box.min[-1]
    return box.min[0], a, math.sqrt(height / a)


def nondimensional_front(front, case):
    """A dam-break front (DataArray from ``dam_break_front``) in Martin & Moyce's (T, Z).

    Returns:
        (T, Z) NumPy arrays: T = n t sqrt(g / a), Z = (x_front - x0) / a.
    """
    x0, a, n = column_scales(case)
    g = case.spec.domain.gravity
    t = front[SECONDS].values
    return n * t * math.sqrt(g / a), (np.asarray(front.values, dtype=float) - x0) / a
