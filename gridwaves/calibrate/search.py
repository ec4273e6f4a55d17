"""The search: values of the moved parameters whose short runs meet every target.

Each target ``t`` with achieved value ``a`` has the residual ``(a - t.value) / t.tolerance``;
the search ends as soon as one run has every residual within 1. A quantity a run does not
show counts as a crest of height and speed 0, or a break beyond the tank (``MISSING``).

- **One parameter** (the usual case: one target): from the start value, steps by the
  secant through the two best runs (by the parameter's model slope while there is one
  run) until two runs bracket the target; then Brent's method on the bracket
  (``scipy.optimize.brentq``). With several workers each round runs that many points: the
  step and points around it while marching, evenly spaced points in the bracket after.
  A step past a bound runs the bound itself; a bound that still falls short is the
  answer: the target is out of reach, and the message names the bound.
- **Several parameters**: bounded least squares (``scipy.optimize.least_squares``,
  trust-region reflective), its Jacobian from forward differences of 5 % of each
  parameter's range, the base point and its neighbours run together (in parallel).
  It ends on a bound with the target unmet: out of reach there.
- **A breaker type alone**: the parameter's range is scanned, nearest to the start
  first, a round per worker count, until a run breaks that way.

A breaking target whose start run never overturns is refused: moving where the force is
cut does not make a wave break.

The runs themselves come from ``evaluate`` (``gridwaves.calibrate.runs``), so the search
can be driven by a model of the water in tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import UserError

MISSING = 1.0e3  # residual, in tolerances, of a break that a run did not show
MARCH_ROUNDS = 12  # secant steps without a bracket before giving up
SCAN_POINTS = 5  # points of a breaker-type scan, at least
JACOBIAN_STEP = 0.05  # of each parameter's range
SAME = 1e-4  # of a parameter's range: points closer than this are one run


@dataclass(frozen=True)
class Trial:
    """One run of the search.

    Attributes:
        values: Parameter -> value it ran with.
        achieved: Target -> what the run gave (float, breaker type, or None).
        source: the run's output file, for messages.
    """

    values: dict
    achieved: dict
    source: str = ""


class OutOfReach(UserError):
    """A target the search cannot meet: the message names the bound or the jump that stops it."""


class NotReached(UserError):
    """The search ended without meeting every target (its runs spent)."""


@dataclass
class Outcome:
    """The search's answer: the best run, whether it meets every target, and every run."""

    best: Trial
    reached: bool
    trials: list = field(default_factory=list)


def residual(target, achieved):
    """(achieved - target) / tolerance; see the module's docstring for what a run did not show.
    A breaker type: 0 when it is the one wanted, else ``MISSING``."""
    if target.quantity.categorical:
        return 0.0 if achieved == target.value else MISSING
    if achieved is None:
        if target.quantity.name in ("break_x", "break_t"):
            return MISSING
        return -target.value / target.tolerance
    return (float(achieved) - target.value) / target.tolerance


class _Spent(Exception):
    pass


class _Met(Exception):
    def __init__(self, trial):
        self.trial = trial


class Problem:
    """The targets, their parameters, and the runs made so far (each point runs once).

    Args:
        pairs: (Target, Parameter) list, from ``parameters.assign``.
        checks: targets that are read but not searched.
        evaluate: list of {Parameter: value} -> list of ``Trial`` (in order).
        parallel: points to run at once (the workers).
        max_runs: the most runs the search may make.
    """

    def __init__(self, pairs, checks, evaluate, parallel=1, max_runs=12):
        self.pairs = list(pairs)
        self.checks = list(checks)
        self.evaluate = evaluate
        self.parallel = max(1, int(parallel))
        self.max_runs = max_runs
        self.trials = {}

    @property
    def parameters(self):
        return [p for _, p in self.pairs]

    def _key(self, point):
        # points closer than SAME of a parameter's range are one run
        return tuple(round((v - p.lower) / ((p.upper - p.lower) * SAME)) for v, p in zip(point, self.parameters))

    def run(self, points):
        """The trials at ``points`` (tuples in parameter order), running those not run yet."""
        keys = [self._key(p) for p in points]
        new = {k: p for k, p in zip(keys, points) if k not in self.trials}
        if new:
            room = self.max_runs - len(self.trials)
            if room <= 0:
                raise _Spent()
            chosen = list(new.items())[:room]
            done = self.evaluate([dict(zip(self.parameters, map(float, p))) for _, p in chosen])
            self.trials.update(zip((k for k, _ in chosen), done))
        return [self.trials[k] for k in keys if k in self.trials]

    def residuals(self, trial):
        return np.array([residual(t, trial.achieved.get(t)) for t, _ in self.pairs])

    def met(self, trial):
        return bool(np.all(np.abs(self.residuals(trial)) <= 1.0))

    def best(self):
        return min(self.trials.values(), key=lambda tr: float(np.max(np.abs(self.residuals(tr)))))

    def outcome(self, trial=None):
        trial = trial or self.best()
        reached = all(t.reached(trial.achieved.get(t)) for t, _ in self.pairs)
        return Outcome(trial, reached, list(self.trials.values()))


def _show(p, x):
    return f"{p.name} = {x:.4g} {p.units}"


def _spread(centre, p, k, step):
    """``centre`` and k - 1 points around it, ``step`` apart, inside the bounds."""
    points = [centre]
    for j in range(1, k):
        offset = step * ((j + 1) // 2) * (1 if j % 2 else -1)
        points.append(p.clip(centre + offset))
    return list(dict.fromkeys(points))


def _bracket(xs, rs):
    """The closest pair of neighbouring runs whose residuals change sign, or None."""
    order = np.argsort(xs)
    xs, rs = np.asarray(xs)[order], np.asarray(rs)[order]
    pairs = [(i, i + 1) for i in range(len(xs) - 1) if np.sign(rs[i]) != np.sign(rs[i + 1])]
    if not pairs:
        return None
    i, j = min(pairs, key=lambda ij: min(abs(rs[ij[0]]), abs(rs[ij[1]])))
    return (xs[i], rs[i]), (xs[j], rs[j])


def _out_of_reach(target, p, bound, trial):
    side = "lower" if bound == p.lower else "upper"
    why = p.bounds_why[0 if side == "lower" else 1]
    return OutOfReach(
        f"--target {target.text!r}: out of reach at these settings: at the search's {side} bound {_show(p, bound)} "
        f"({why}) the run gives {target.show(trial.achieved.get(target))} (target {target.show(target.value)}), "
        f"and the target lies beyond it (run: {trial.source})")


def _refuse_no_break(problem, trial):
    """A breaking target whose start run never breaks has nothing to move: out of reach."""
    for t, p in problem.pairs:
        if t.quantity.name in ("break_x", "break_t") and trial.achieved.get(t) is None:
            raise OutOfReach(f"--target {t.text!r}: out of reach at these settings: the run at the start "
                             f"({_show(p, trial.values[p])}) never overturns, so there is no break to move; wave "
                             f"{t.wave} breaks with a higher H or on a finer grid (docs/response.md; run: "
                             f"{trial.source})")  # fmt: skip


def _solve_one(problem):
    (t, p), k = problem.pairs[0], problem.parallel
    width = p.upper - p.lower
    _refuse_no_break(problem, problem.run([(x,) for x in _spread(p.start, p, k, 0.1 * width)])[0])
    for _ in range(MARCH_ROUNDS):
        best = problem.best()
        if problem.met(best):
            return best
        trials = list(problem.trials.values())
        xs = [tr.values[p] for tr in trials]
        rs = [residual(t, tr.achieved.get(t)) for tr in trials]
        found = _bracket(xs, rs)
        if found is not None:
            return _refine(problem, t, p, *found)
        order = np.argsort(np.abs(rs))
        x1, r1 = xs[order[0]], rs[order[0]]
        model = _model_slope(t, p, x1, trials[order[0]])
        slope = model
        if len(xs) > 1 and xs[order[1]] != x1:
            secant = (rs[order[1]] - r1) / (xs[order[1]] - x1)
            if np.sign(secant) == np.sign(model):  # a secant that points the wrong way (or flat) is noise
                slope = secant
        step = -r1 / slope
        nxt = p.clip(x1 + step)
        if nxt != x1 + step and any(abs(x - nxt) <= 1e-9 * width for x in xs):
            trial = problem.run([(nxt,)])[0]
            raise _out_of_reach(t, p, nxt, trial)
        problem.run([(x,) for x in _spread(nxt, p, k, max(0.25 * abs(step), 0.02 * width))])
    return problem.best()


def _model_slope(t, p, x, trial):
    """d(residual)/d(parameter) at ``x`` from the parameter's model (``Parameter.slope``);
    never 0."""
    if p.slope is not None:
        return p.slope / t.tolerance
    achieved = trial.achieved.get(t)
    if achieved is None or float(achieved) == 0 or x == 0:
        # nothing to scale: as if the target lay at twice the parameter
        return t.value / (x or 1.0) / t.tolerance
    return float(achieved) / x / t.tolerance


def _refine(problem, t, p, lo, hi):
    """Narrow a bracket ((x, r), (x, r)) until a run meets the target."""
    from scipy.optimize import brentq

    (a, ra), (b, rb) = lo, hi
    if problem.parallel == 1:
        def f(x):
            trial = problem.run([(x,)])[0]
            if problem.met(trial):
                raise _Met(trial)
            return residual(t, trial.achieved.get(t))

        try:
            brentq(f, a, b, xtol=1e-4 * (p.upper - p.lower), maxiter=problem.max_runs)
        except _Met as met:
            return met.trial
        except RuntimeError:
            pass
    else:
        while True:
            k = problem.parallel
            falsi = a - ra * (b - a) / (rb - ra)
            points = sorted({falsi, *np.linspace(a, b, k + 1)[1:-1][: k - 1]})
            trials = problem.run([(x,) for x in points])
            for trial in trials:
                if problem.met(trial):
                    return trial
            xs = [a, *(tr.values[p] for tr in trials), b]
            rs = [ra, *(residual(t, tr.achieved.get(t)) for tr in trials), rb]
            (a, ra), (b, rb) = _bracket(xs, rs)
            if b - a <= 1e-4 * (p.upper - p.lower):
                break
    return _jump(problem, t, p)


def _jump(problem, t, p):
    """The answer to a bracket narrowed to nothing without a run meeting the target."""
    xs = [tr.values[p] for tr in problem.trials.values()]
    rs = [residual(t, tr.achieved.get(t)) for tr in problem.trials.values()]
    order = np.argsort(xs)
    pairs = [(order[i], order[i + 1]) for i in range(len(xs) - 1) if np.sign(rs[order[i]]) != np.sign(rs[order[i + 1]])]
    i, j = min(pairs, key=lambda ij: abs(xs[ij[1]] - xs[ij[0]]))
    ta, tb = (problem.run([(xs[k],)])[0] for k in (i, j))
    raise OutOfReach(f"--target {t.text!r}: out of reach at these settings: the water jumps past it between "
                     f"{_show(p, xs[i])} ({t.show(ta.achieved.get(t))}) and {_show(p, xs[j])} "
                     f"({t.show(tb.achieved.get(t))})")


def _solve_many(problem):
    from scipy.optimize import least_squares

    params = problem.parameters
    lo = np.array([p.lower for p in params])
    hi = np.array([p.upper for p in params])
    h = JACOBIAN_STEP * (hi - lo)
    chosen = {}  # x -> its neighbours, chosen once: fun runs them, jac reads them

    def neighbours(x):
        key = tuple(x)
        if key not in chosen:
            # each step towards its target, as the best run so far says: a forcing past what
            # the water follows (a celerity above the free crest's speed) shows no change beyond it
            toward = -np.sign(problem.residuals(problem.best()))
            out = []
            for i in range(len(x)):
                y = np.array(x, dtype=float)
                step = h[i] if toward[i] >= 0 else -h[i]
                y[i] = y[i] + step if lo[i] <= y[i] + step <= hi[i] else y[i] - step
                out.append(y)
            chosen[key] = out
        return chosen[key]

    def fun(x):
        trial = problem.run([tuple(x), *map(tuple, neighbours(x))])[0]
        if problem.met(trial):
            raise _Met(trial)
        return problem.residuals(trial)

    def jac(x):
        here = problem.run([tuple(x)])[0]
        base = problem.residuals(here)
        columns = []
        for i, y in enumerate(neighbours(x)):
            trial = problem.run([tuple(y)])[0]
            column = (problem.residuals(trial) - base) / (trial.values[params[i]] - x[i])
            if abs(column[i]) * h[i] < 0.5:
                # no change its target can see (within half a tolerance): the parameter's model
                # slope instead, so that the search leaves a plateau (a forcing the water no
                # longer follows) rather than stopping on it
                column[i] = _model_slope(problem.pairs[i][0], params[i], x[i], here)
            columns.append(column)
        return np.stack(columns, axis=1)

    x0 = np.array([p.start for p in params])
    _refuse_no_break(problem, problem.run([tuple(x0)])[0])  # alone: its residuals point the first differences
    try:
        result = least_squares(fun, x0, jac=jac, bounds=(lo, hi), x_scale=hi - lo, method="trf",
                               max_nfev=problem.max_runs)  # fmt: skip
    except _Met as met:
        return met.trial
    best = problem.run([tuple(result.x)])[0]
    for (t, p), r, x in zip(problem.pairs, problem.residuals(best), result.x):
        for bound in (p.lower, p.upper):
            if abs(r) > 1.0 and abs(x - bound) <= 1e-3 * (p.upper - p.lower):
                raise _out_of_reach(t, p, bound, best)
    return best


def _scan_breaker(problem):
    (t, p), k = problem.pairs[0], problem.parallel
    points = sorted({*np.linspace(p.lower, p.upper, max(SCAN_POINTS, k)), p.start}, key=lambda x: abs(x - p.start))
    for i in range(0, len(points), k):
        trials = problem.run([(x,) for x in points[i: i + k]])
        matches = [tr for tr in trials if tr.achieved.get(t) == t.value]
        if matches:
            return min(matches, key=lambda tr: abs(tr.values[p] - p.start))
    seen = sorted({str(tr.achieved.get(t)) for tr in problem.trials.values()})
    raise OutOfReach(f"--target {t.text!r}: out of reach at these settings: no run over {p.name} from "
                     f"{p.lower:.4g} to {p.upper:.4g} {p.units} ({', '.join(p.bounds_why)}) breaks as {t.value} "
                     f"(the runs gave: {', '.join(seen)})")  # fmt: skip


def search(problem):
    """Run the search of ``problem`` (a ``Problem``).

    Returns:
        ``Outcome``: the best run, and whether it meets every target (not when the runs,
        ``max_runs``, were spent first, or the secant steps found no bracket).

    Raises:
        OutOfReach: a target is beyond a parameter bound, or the water jumps past it.
    """
    try:
        if len(problem.pairs) == 1 and problem.pairs[0][0].quantity.categorical:
            trial = _scan_breaker(problem)
        elif len(problem.pairs) == 1:
            trial = _solve_one(problem)
        else:
            trial = _solve_many(problem)
    except _Spent:
        trial = None  # the best run so far
    return problem.outcome(trial)
