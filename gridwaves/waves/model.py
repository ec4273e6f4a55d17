"""Resolved waves: every parameter of the force model as a final number.

A case's ``[[wave]]`` tables leave some parameters to be derived (the depth from the
bed, the celerity from the paper's omega, the breaking point from a breaking time).
``resolve_waves`` does that once; both twins of the model (``reference.py`` in NumPy,
``forcing.py`` in Warp) then read the same ``Wave`` objects.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, replace

import numpy as np

from ..errors import UserError

NO_BREAK = 1.0e30  # an x_break that the crest never reaches


@dataclass(frozen=True)
class Wave:
    """One wave of the model, all in SI units (m, s, m s-1, degrees for direction).

    ``x_shoal`` and ``x_break`` are positions along the direction of travel,
    measured from ``origin``. ``curves`` maps a parameter name to a (time since
    start_time, factor) polyline. ``crest_profile`` is a (lateral offset, factor on
    H) polyline or None.
    """

    height: float
    depth: float
    celerity: float
    lambda_x: float = 1.0
    lambda_z: float = 32.5
    x_shoal: float = 0.0
    x_break: float = NO_BREAK
    start_time: float = 0.0
    direction: float = 0.0
    origin: tuple = (0.0, 0.0)
    crest_width: float = math.inf
    crest_edge: float = 0.0
    crest_profile: tuple | None = None
    curves: dict = field(default_factory=dict)
    gravity: float = 9.81
    name: str = ""

    @property
    def shape_factor(self):
        """A = sqrt(3 H / (4 d^3)) (m-1), the solitary-wave shape factor."""
        return math.sqrt(3.0 * self.height / (4.0 * self.depth**3))

    @property
    def peak_ax(self):
        """Largest horizontal acceleration, 0.5 sqrt(g d) |lambda_x| (m s-2), at A dz = asinh(1)."""
        return 0.5 * math.sqrt(self.gravity * self.depth) * abs(self.lambda_x)

    @property
    def peak_az(self):
        """Largest vertical acceleration, H |lambda_z| (m s-2), on the crest."""
        return self.height * abs(self.lambda_z)

    def crest_position(self, t):
        """Position of the forcing crest along the direction of travel at time t (m)."""
        tau = np.maximum(np.asarray(t, dtype=float) - self.start_time, 0.0)
        curve = self.curves.get("celerity")
        travelled = tau if curve is None else polyline_integral(curve, tau)
        return self.x_shoal + self.celerity * travelled

    def breaking_time(self):
        """Simulated time at which the crest reaches x_break (s), or inf."""
        if abs(self.x_break) >= NO_BREAK or self.celerity == 0.0:
            return math.inf
        need = (self.x_break - self.x_shoal) / self.celerity
        if need < 0:
            return self.start_time
        curve = self.curves.get("celerity")
        if curve is None:
            return self.start_time + need
        # invert the travelled distance, which is monotone in time where the factor > 0
        lo, hi = 0.0, 1.0
        while polyline_integral(curve, hi) < need:
            hi *= 2.0
            if hi > 1.0e6:
                return math.inf
        for _ in range(80):
            mid = 0.5 * (lo + hi)
            if polyline_integral(curve, mid) < need:
                lo = mid
            else:
                hi = mid
        return self.start_time + hi

    def with_changes(self, **changes):
        return replace(self, **changes)


def polyline_value(points, x):
    """Piecewise-linear value of (x, y) points at x, held constant beyond the ends."""
    xs = np.array([p[0] for p in points], dtype=float)
    ys = np.array([p[1] for p in points], dtype=float)
    return np.interp(x, xs, ys)


def polyline_integral(points, x):
    """Integral from 0 to x (x >= 0) of the polyline, held constant beyond its ends."""
    xs = np.array([p[0] for p in points], dtype=float)
    ys = np.array([p[1] for p in points], dtype=float)
    x = np.asarray(x, dtype=float)
    # Nodes: 0, every interior point in (0, x), and x itself; the integrand is linear
    # between consecutive nodes, so the trapezoid rule on them is exact.
    grid = np.concatenate(([0.0], xs[(xs > 0.0)]))
    flat = x.reshape(-1)
    out = np.empty_like(flat)
    for n, xe in enumerate(flat):
        nodes = np.concatenate((grid[grid < xe], [xe]))
        vals = np.interp(nodes, xs, ys)
        out[n] = np.sum(0.5 * (vals[1:] + vals[:-1]) * np.diff(nodes))
    return out.reshape(x.shape) if x.shape else float(out[0])


# Wave fields that resolve_waves derives; every other field of Wave is copied from the
# [[wave]] table key of the same name, so a new parameter is a field here and in the schema
DERIVED = ("depth", "celerity", "x_break", "origin", "crest_width", "crest_edge", "crest_profile", "curves",
           "gravity", "name")  # fmt: skip
COPIED = tuple(f.name for f in dataclasses.fields(Wave) if f.name not in DERIVED)


def resolve_waves(case) -> tuple[Wave, ...]:
    """The case's ``[[wave]]`` tables as resolved ``Wave`` objects.

    Raises:
        UserError: a wave starts where there is no water and gives no depth.
    """
    spec = case.spec
    out = []
    for i, w in enumerate(spec.wave):
        theta = math.radians(w.direction)
        x0, y0 = w.origin
        shoal_x = x0 + w.x_shoal * math.cos(theta)
        depth = w.depth
        if depth is None:
            depth = spec.water.level - float(spec.bed.elevation(shoal_x))
            if depth <= 0.0:
                raise UserError(
                    f"case file {case.path}: wave[{i}].depth: the shoaling point (x = {shoal_x:.3g} m) is dry; "
                    "give the wave a depth (m) or move x_shoal into the water"
                )
        curves = {k: v for k, v in w.curves.model_dump().items() if v is not None}
        curves = {k: tuple(tuple(p) for p in v) for k, v in curves.items()}
        wave = Wave(
            **{name: getattr(w, name) for name in COPIED},
            depth=depth,
            celerity=w.speed,
            x_break=(NO_BREAK if w.speed >= 0 else -NO_BREAK) if w.x_break is None else w.x_break,
            origin=tuple(w.origin),
            crest_width=math.inf if w.crest_width is None else w.crest_width,
            crest_edge=(min(depth, (w.crest_width or math.inf) / 2) if w.crest_edge is None else w.crest_edge),
            crest_profile=None if w.crest_profile is None else tuple(tuple(p) for p in w.crest_profile),
            curves=curves,
            gravity=spec.domain.gravity,
            name=w.name or f"wave{i}",
        )
        if w.break_time is not None:
            wave = wave.with_changes(x_break=float(wave.crest_position(w.start_time + w.break_time)))
        out.append(wave)
    return tuple(out)
