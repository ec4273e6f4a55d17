"""Chart data: the Pareto front, the dam-break and convergence errors, and stability outcomes,
from sweep folders whose member files the real writer made from prescribed surfaces."""

import math

import numpy as np
import pandas as pd
import pytest

from gridwaves.analysis.validation import MARTIN_MOYCE_1952
from gridwaves.analysis.validation import GATE_SHIFT
from gridwaves.charts.speed_accuracy import chart_speed_accuracy, dam_break_error, pareto_front
from gridwaves.charts.stability import agreement, chart_stability, limit_position, map_axes
from gridwaves.errors import UserError
from gridwaves.synthetic import solitary_surface, write_run
from gridwaves.sweep import status as S
from gridwaves.sweep.spec import load_sweep
from gridwaves.sweep.summary import build_summary, member_paths, open_summary, write_summary
from tests.conftest import CASES
from tests.unit.test_sweep_status import overturning

T_EXP, Z_EXP = np.array(MARTIN_MOYCE_1952["T"]), np.array(MARTIN_MOYCE_1952["Z"])
IN_RANGE = (T_EXP >= 0.5) & (T_EXP <= 3.0)


def test_pareto_front_of_known_points():
    cost = [1.0, 2.0, 3.0, 4.0, 2.0, math.nan, 5.0, 0.5]
    error = [10.0, 5.0, 6.0, 1.0, 5.0, 0.1, 1.0, 20.0]
    # C (3, 6) loses to B (2, 5); G (5, 1) to D (4, 1); a tie (B, E) keeps both; F has no cost
    assert list(pareto_front(cost, error)) == [True, True, False, True, True, False, False, True]
    assert not pareto_front([], []).any()


def test_dam_break_error_against_martin_and_moyce():
    # a front that is the table itself, read with the gate shift, has no error; one 10 % ahead has 10 %
    T = np.union1d(np.linspace(0.0, 4.0, 81), T_EXP - GATE_SHIFT)
    Z = np.interp(T + GATE_SHIFT, T_EXP, Z_EXP)
    assert dam_break_error(T, Z) == pytest.approx(0.0, abs=1e-12)
    assert dam_break_error(T, 1.1 * Z) == pytest.approx(0.1, rel=1e-12)
    # only 0.5 <= T <= 3 counts: a front wrong outside it is not charged
    assert dam_break_error(T, np.where(T + GATE_SHIFT > 3.2, 2 * Z, Z)) == pytest.approx(0.0, abs=1e-12)
    # a run that stops before the last T needed has no error to show
    assert math.isnan(dam_break_error(T[T < 2.0], Z[T < 2.0]))


def make_sweep(tmp_path, body, case, surfaces):
    """A sweep folder as ``gridwaves sweep`` leaves it, with each member's file made by ``surfaces(member)``.

    ``surfaces`` returns (indicator, step_delay) for a member that runs, or a finished record
    (unstable or failed) for one that does not.
    """
    sweep = tmp_path / "s.toml"
    sweep.write_text(f'case = "{(CASES / case).as_posix()}"\n' + body)
    spec = load_sweep(sweep)
    out = tmp_path / "out"
    (out / "members").mkdir(parents=True)
    records = {}
    for m in spec.unique_members():
        files = member_paths(out, m)
        made = surfaces(m)
        if isinstance(made, dict):
            record = made
        else:
            indicator, delay = made
            write_run(files["output"], m.case, indicator, backend=m.backend, step_delay=delay)
            info = S.inspect_output(files["output"], m.case.spec.time.duration)
            record = {"status": S.outcome_of(info), **{k: v for k, v in info.items() if k != "complete"}}
        S.write_record(files["record"], record)
        records[m.id] = record
    write_summary(build_summary(spec, records, out), out / "summary.nc")
    return out


def test_dam_break_errors_from_member_files(tmp_path):
    """Fronts running at Z = 1 + k T on two grids; the chart's error is the table's, to within a cell."""
    slopes = {0.005: 1.0, 0.0025: 1.3}

    def surfaces(m):
        cell, a, n = m.case.spec.domain.cell_size, 0.1, math.sqrt(2.0)  # the case's column: a = 0.1 m, n^2 = 2
        k = slopes[cell]

        def indicator(t, x, y, z):
            front = a * (1.0 + k * n * t * math.sqrt(9.81 / a))  # x0 = 0
            return z - np.where(x < front, 0.05, -1.0) + 0.0 * x

        return indicator, 0.0

    out = make_sweep(tmp_path, """
[set]
"output.interval" = 0.01
"output.fields" = ["eta", "h"]
[[axis]]
key = "domain.cell_size"
values = [0.005, 0.0025]
""", "dam_break_2d.toml", surfaces)
    png = chart_speed_accuracy(out)
    assert png == out / "speed_accuracy.png" and png.stat().st_size > 10_000
    data = pd.read_csv(out / "speed_accuracy.csv")
    for _, row in data.iterrows():
        k = slopes[row["cell_size"]]
        expected = np.max(np.abs((1.0 + k * (T_EXP[IN_RANGE] - GATE_SHIFT)) / Z_EXP[IN_RANGE] - 1.0))
        # the file's front is found to within one cell, and Z = x / a is smallest (1.22) at T = 0.84
        assert abs(row["error"] - expected) <= row["cell_size"] / (0.1 * Z_EXP[IN_RANGE].min())
        assert row["reference"] == "Martin & Moyce 1952" and row["status"] == "completed"
        assert row["wall_per_simulated_second"] > 0


# still-water offsets (m) of each run's surface: the RMS difference of two runs is the difference of offsets
OFFSETS = {("grid", 0.02): 0.010, ("grid", 0.01): 0.0, ("sph", 0.02): -0.006, ("sph", 0.01): 0.004}


def test_convergence_errors_against_the_finest_run_of_each_backend(tmp_path):
    def surfaces(m):
        level = m.case.spec.water.level
        base = solitary_surface(level, 0.05, level, 1.5, 1.0)
        shift = OFFSETS[(m.backend, m.case.spec.domain.cell_size)]
        return (lambda t, x, y, z: base(t, x, y, z) - shift), 0.0

    out = make_sweep(tmp_path, """
[set]
"time.duration" = 0.2
"output.interval" = 0.1
"output.fields" = ["eta"]
"output.gauges" = []
[[axis]]
key = "domain.cell_size"
values = [0.02, 0.01]
[[axis]]
key = "backend"
values = ["grid", "sph"]
""", "plunging_2d.toml", surfaces)
    chart_speed_accuracy(out)
    data = pd.read_csv(out / "speed_accuracy.csv").set_index(["backend", "cell_size"])
    finest = {b: data.loc[(b, 0.01), "member"] for b in ("grid", "sph")}
    # linear regridding of the sech^2 crest between 0.01 m centres errs by h^2/8 max|eta''| < 1e-5 m
    tol = 1e-5
    for (backend, cell), row in data.iterrows():
        other = "sph" if backend == "grid" else "grid"
        assert row["reference"] == finest[backend] and row["other_reference"] == finest[other]
        own = abs(OFFSETS[(backend, cell)] - OFFSETS[(backend, 0.01)])
        assert row["error"] == pytest.approx(own, abs=tol)
        cross = abs(OFFSETS[(backend, cell)] - OFFSETS[(other, 0.01)])
        assert row["error_vs_other_backend"] == pytest.approx(cross, abs=tol)
    assert data.loc[("sph", 0.02), "sph_spacing"] == 0.01  # SPH's default spacing: half the cell
    assert data.loc[("sph", 0.02), "resolution"] == 0.01 and data.loc[("grid", 0.02), "resolution"] == 0.02


def test_speed_accuracy_refuses_a_sweep_with_nothing_finished(tmp_path):
    out = make_sweep(tmp_path, '[[axis]]\nkey = "time.cfl"\nvalues = [0.5, 0.8]\n', "plunging_2d.toml",
                     lambda m: {"status": S.UNSTABLE, "reason": "NaN in velocity"})  # fmt: skip
    with pytest.raises(UserError, match="no member has run to its case duration"):
        chart_speed_accuracy(out)
    with pytest.raises(UserError, match="has no summary.nc: run `gridwaves sweep"):
        chart_speed_accuracy(tmp_path)


def test_stability_outcomes_from_member_files(tmp_path):
    # (height, omega) -> grid and SPH outcome; runs that end are classified from their files
    plan = {(0.24, 0.002): ("swell", "swell"), (0.24, 0.2): ("breaking", "unstable"),
            (0.6, 0.002): ("breaking", "breaking"), (0.6, 0.2): ("unstable", "failed")}  # fmt: skip

    def surfaces(m):
        level = m.case.spec.water.level
        wanted = plan[(m.parameters["wave.0.height"], m.parameters["wave.0.omega"])][m.backend == "sph"]
        if wanted == "swell":
            return solitary_surface(level, 0.05, level, 1.5, 1.0), 0.0
        if wanted == "breaking":
            return overturning(level, 2.0, 2.3, 0.1), 0.0
        if wanted == "unstable":
            return {"status": S.UNSTABLE, "reason": "particle speed above output.max_speed", "unstable": {"time": 0.1}}
        return {"status": S.FAILED, "reason": "ran past the sweep's timeout of 60 s and was stopped"}

    out = make_sweep(tmp_path, """
[set]
"domain.cell_size" = 0.02
"time.duration" = 0.2
"output.interval" = 0.1
"output.fields" = ["eta"]
"output.gauges" = []
[[axis]]
key = "wave.0.omega"
values = [0.002, 0.2]
[[axis]]
key = "wave.0.height"
values = [0.24, 0.6]
[[axis]]
key = "backend"
values = ["grid", "sph"]
""", "plunging_2d.toml", surfaces)
    summary = open_summary(out)
    assert map_axes(summary) == ("wave.0.omega", "wave.0.height")  # height goes up the map
    png = chart_stability(out)
    assert png.stat().st_size > 10_000
    table = pd.read_csv(out / "stability.csv")
    for _, r in table.iterrows():
        grid, sph = plan[(r["wave.0.height"], r["wave.0.omega"])]
        assert r["outcome"] == (grid if r["backend"] == "grid" else sph)
        assert r["other_backend_outcome"] == (sph if r["backend"] == "grid" else grid)
    onsets = table.loc[table["outcome"] == "breaking", "breaking_onset_time"]
    assert len(onsets) == 3 and list(onsets) == pytest.approx([0.1] * 3)


def test_agreement_of_two_backends():
    assert agreement("swell", "swell") == agreement("unstable", "unstable") == 0
    assert agreement("swell", "breaking") == 1
    assert agreement("breaking", "unstable") == 2 and agreement("failed", "swell") == 3
    assert agreement("unstable", "failed") == 4
    assert agreement("pending", "swell") == 5


def test_paper_limits_fall_between_the_swept_values():
    assert limit_position([0.12, 0.24, 0.6, 0.8], 0.5) == pytest.approx(1 + (0.5 - 0.24) / (0.6 - 0.24))
    assert limit_position([0.2, 0.1, 0.05], 0.1) == pytest.approx(1.0)  # decreasing values
    assert limit_position([0.12, 0.24], 0.5) is None  # outside the swept range
    assert limit_position([0.1, 0.3, 0.2], 0.25) is None  # not monotonic


def test_stability_map_needs_one_or_two_parameters(tmp_path):
    ds = build_summary(load_sweep(_three_axes(tmp_path)), {}, tmp_path)
    with pytest.raises(UserError, match="draws one or two parameters; this sweep varies 3"):
        map_axes(ds)


def _three_axes(tmp_path):
    path = tmp_path / "three.toml"
    path.write_text(f'case = "{(CASES / "plunging_2d.toml").as_posix()}"\n' + "".join(
        f'[[axis]]\nkey = "{k}"\nvalues = [{a}, {b}]\n' for k, a, b in
        (("wave.0.height", 0.1, 0.2), ("wave.0.omega", 0.001, 0.002), ("time.cfl", 0.5, 1.0))))  # fmt: skip
    return path
