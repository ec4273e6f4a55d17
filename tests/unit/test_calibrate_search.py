"""gridwaves calibrate without the solver: targets and their refusals, which parameter
moves for which target, and the search driven by a model of the water (a smooth,
monotone response, as the runs show it, with a resolution step like a grid's)."""

import math
import re

import pytest

from gridwaves.calibrate.limits import refuse_unreachable
from gridwaves.calibrate.parameters import assign
from gridwaves.calibrate.search import OutOfReach, Problem, Trial, search
from gridwaves.calibrate.targets import parse_target, parse_targets
from gridwaves.cli import main
from gridwaves.errors import EXIT_BAD_INPUT, UserError
from gridwaves.waves import load_waves
from tests.conftest import CASES, case_with

PLUNGING = case_with("plunging_2d.toml")  # H 0.24 m, d 0.2 m, c 2 m/s, x_shoal 0.5, x_break 2.5, sponge from 5 m
OVERTAKING = case_with("overtaking_2d.toml")  # d 0.25 m, waves "slow high" and "fast small"


class Water:
    """A model of what runs give: crest height and speed grow with H and c (the speed no
    faster than sqrt(g (d + H))), the break lags x_break by a third of a depth; values are
    rounded to 1 mm, 1 mm/s, 1 cm and 0.01 s, as a grid sees them."""

    def __init__(self, case, jump_at=None):
        self.case = case
        self.jump_at = jump_at  # a height above which the crest is half as high again
        self.points = []

    def response(self, values):
        w = load_waves(self.case)[0]
        p = {par.name: v for par, v in values.items()}
        h, c = p.get("height", w.height), p.get("celerity", w.celerity)
        x_break, start = p.get("x_break", w.x_break), p.get("start_time", w.start_time)
        crest = 0.3 * h + 0.2 * h * h
        if self.jump_at is not None and h > self.jump_at:
            crest *= 1.5
        speed = min(0.9 * c, math.sqrt(9.81 * (w.depth + 0.5 * crest)))
        onset = start + (x_break - w.x_shoal) / c + 0.1
        return {"crest_height": round(crest, 3), "crest_speed": round(speed, 3),
                "break_x": round(x_break + w.depth / 3, 2), "break_t": round(onset, 2),
                "breaker": "plunging" if h > 0.3 else "spilling" if h > 0.15 else "none"}  # fmt: skip

    def __call__(self, targets):
        def evaluate(points):
            self.points.append(len(points))
            out = []
            for values in points:
                r = self.response(values)
                out.append(Trial(dict(values), {t: r[t.quantity.name] for t in targets}, "model"))
            return out

        return evaluate


def solve(texts, case=PLUNGING, parallel=1, max_runs=12, water=None):
    targets = parse_targets(texts, case)
    waves = load_waves(case)
    refuse_unreachable(targets, case, waves)
    pairs, checks = assign(targets, case, waves)
    water = water or Water(case)
    outcome = search(Problem(pairs, checks, water(targets), parallel=parallel, max_runs=max_runs))
    return outcome, pairs, water


@pytest.mark.parametrize("text, wave, value, tol, at_x", [
    ("crest_height=0.15@x=4.0", 0, 0.15, 0.0075, 4.0),
    ("crest_height=0.15+-0.01@x=4", 0, 0.15, 0.01, 4.0),
    ("1:crest_speed=0.6", 1, 0.6, 0.018, None),
    ("fast small:break_x=4.5", 1, 4.5, 0.02, None),
    ("break_t=1.4", 0, 1.4, 0.04, None),  # two frames of 0.02 s
    ("breaker=plunging", 0, "plunging", 0.0, None),
])  # fmt: skip
def test_targets_read(text, wave, value, tol, at_x):
    t = parse_target(text, OVERTAKING, frame_interval=0.02)
    assert (t.wave, t.value, t.at_x) == (wave, value, at_x)
    assert t.tolerance == pytest.approx(tol)


@pytest.mark.parametrize("text, words", [
    ("crest_height", "cannot read it"),
    ("height=0.1", "unknown quantity 'height'; the quantities are crest_height, crest_speed"),
    ("crest_height=tall", "the value 'tall' is not a number"),
    ("crest_height=-0.1", "crest_height must be above 0 m"),
    ("crest_speed=inf", "the value must be a finite number"),
    ("break_x=3@x=2", "break_x takes no place"),
    ("crest_height=0.1@z=2", "a place is written @x=X"),
    ("crest_height=0.1+-0", "the tolerance after +- must be above 0"),
    ("breaker=crashing", "unknown breaker type 'crashing'; the types are spilling, plunging, surging, none"),
    ("breaker=plunging+-1", "a breaker type takes no tolerance"),
    ("2:break_t=1", "the case has no wave 2; its waves are 0 (slow high), 1 (fast small)"),
    ("slow:break_t=1", "no wave is named 'slow'"),
])  # fmt: skip
def test_bad_targets_name_what_to_give(text, words):
    with pytest.raises(UserError, match=re.escape(f"--target {text!r}: {words}")) as err:
        parse_target(text, OVERTAKING)
    assert "a target is [WAVE:]QUANTITY=VALUE[+-TOL][@x=X]" in str(err.value)


def test_a_target_given_twice_or_none():
    with pytest.raises(UserError, match="set the same wave 0 break_x; give it once"):
        parse_targets(["break_x=3", "0:break_x=3.2"], PLUNGING)
    with pytest.raises(UserError, match="give at least one --target"):
        parse_targets([], PLUNGING)


@pytest.mark.parametrize("case, text, words", [
    (OVERTAKING, "crest_speed=2.5", "no crest over d = 0.25 m travels faster than 2.09 m/s at these settings"),
    (PLUNGING, "crest_height=0.5", "the tank's lid is 0.4 m above the still water"),
    (PLUNGING, "break_x=5.5", "x = 5.5 m is out of the wave's reach: its crest ends at the sponge on x_max, from 5 m"),
    (PLUNGING, "crest_height=0.1@x=0.2", "out of the wave's reach: the wave's force starts at its x_shoal = 0.5 m"),
    (PLUNGING, "break_t=3.5", "the case ends at t = 3 s; raise time.duration"),
])  # fmt: skip
def test_targets_no_setting_reaches_are_refused_with_their_bound(case, text, words):
    targets = parse_targets([text], case)
    with pytest.raises(UserError, match=re.escape(words)):
        refuse_unreachable(targets, case, load_waves(case))


def test_each_target_moves_a_parameter_of_its_own():
    targets = parse_targets(["break_t=1.5", "break_x=3.0", "breaker=plunging"], PLUNGING)
    pairs, checks = assign(targets, PLUNGING, load_waves(PLUNGING))
    assert {t.quantity.name: p.name for t, p in pairs} == {"break_t": "start_time", "break_x": "x_break"}
    assert [t.quantity.name for t in checks] == ["breaker"]  # beside others, a breaker type is checked
    both = parse_targets(["crest_height=0.05@x=2", "crest_height=0.06@x=3"], PLUNGING)
    with pytest.raises(UserError, match=r"already move height; each target of a wave moves a parameter of its own"):
        assign(both, PLUNGING, load_waves(PLUNGING))


@pytest.mark.parametrize("parallel", [1, 3])
def test_one_target_is_reached_within_its_tolerance(parallel):
    outcome, pairs, water = solve(["crest_height=0.12+-0.002"], parallel=parallel)
    assert outcome.reached
    (t, p), = pairs
    assert abs(outcome.best.achieved[t] - 0.12) <= 0.002
    assert p.lower <= outcome.best.values[p] <= p.upper
    assert len(outcome.trials) <= (5 if parallel == 1 else 12)
    assert max(water.points) == parallel  # each round ran as many points as there are workers


def test_a_break_position_moves_x_break():
    outcome, pairs, _ = solve(["break_x=3.4"])
    (t, p), = pairs
    assert outcome.reached and p.name == "x_break"
    assert outcome.best.values[p] == pytest.approx(3.4 - 0.2 / 3, abs=0.04)


def test_several_targets_of_one_wave_together():
    outcome, pairs, _ = solve(["crest_height=0.1+-0.003", "crest_speed=1.4+-0.03", "break_x=3.0"], max_runs=40)
    assert outcome.reached, {t.text: outcome.best.achieved[t] for t, _ in pairs}


def test_a_target_past_a_parameter_bound_is_refused_with_that_bound():
    # the highest forcing the search allows is H = 0.36 m, 90 % of the 0.4 m under the lid (3 d would be 0.6 m);
    # the model's crest there is 0.134 m
    with pytest.raises(OutOfReach, match=r"at the search's upper bound height = 0.36 m \(90 % of the room under "
                                         r"the lid\) the run gives 0.134 m \(target 0.3 m\), and the target lies "
                                         r"beyond it"):
        solve(["crest_height=0.3"])


def test_a_jump_over_the_target_is_refused_with_where_it_jumps():
    with pytest.raises(OutOfReach, match=r"the water jumps past it between height = 0.3\d* m .* and height = 0.3\d* m"):
        solve(["crest_height=0.12"], water=Water(PLUNGING, jump_at=0.3), max_runs=30)


def test_a_breaker_type_alone_is_scanned_nearest_first():
    outcome, pairs, _ = solve(["breaker=spilling"], parallel=2)
    (t, p), = pairs
    assert outcome.reached and 0.15 < outcome.best.values[p] <= 0.3
    with pytest.raises(OutOfReach, match="no run over height from 0.01 to 0.36 m .* breaks as surging"):
        solve(["breaker=surging"])


def test_bad_target_on_the_command_line_exits_2_without_a_traceback(capsys):
    code = main(["calibrate", str(CASES / "plunging_2d.toml"), "--target", "crest_height=0.1@y=3"])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT
    assert "--target 'crest_height=0.1@y=3': a place is written @x=X" in err and "Traceback" not in err


def response_map(folder, values, measured, key="wave.0.height", variable="crest_height", backend="grid"):
    """A response-map summary over one case key, as gridwaves sweep writes one (the variables calibrate reads)."""
    import numpy as np
    import xarray as xr

    shape = (len(values), 1)
    dims = (key, "backend")
    ds = xr.Dataset({"status": (dims, np.full(shape, "completed", dtype=object)),
                     variable: (dims, np.reshape(measured, shape)),
                     "breaker_type": (dims, np.full(shape, "none", dtype=object))},
                    coords={key: list(values), "backend": [backend]})  # fmt: skip
    folder.mkdir()
    ds.to_netcdf(folder / "summary.nc")
    return folder


def test_a_response_map_gives_the_first_guess(tmp_path):
    from gridwaves.calibrate.first_guess import first_guess

    folder = response_map(tmp_path / "map", [0.1, 0.2, 0.3, 0.4], [0.03, 0.07, 0.11, 0.13])
    targets = parse_targets(["crest_height=0.08", "crest_speed=1.5"], PLUNGING)
    pairs, _ = assign(targets, PLUNGING, load_waves(PLUNGING))
    lines = []
    guessed = dict((t.quantity.name, p) for t, p in first_guess(folder, pairs, "grid", PLUNGING, lines.append))
    # between the cells of 0.07 and 0.11 m, a quarter of the way: H = 0.225 m
    assert guessed["crest_height"].start == pytest.approx(0.225)
    assert guessed["crest_speed"].start == 2.0  # the map does not sweep c: the case's
    assert lines == [f"first guess from {folder}: wave.0.height = 0.225 m, wave.0.celerity = 2 m/s"]
    with pytest.raises(UserError, match="the map has no sph runs"):
        first_guess(folder, pairs, "sph", PLUNGING, lines.append)
    speed_only = assign(parse_targets(["crest_speed=1.5"], PLUNGING), PLUNGING, load_waves(PLUNGING))[0]
    with pytest.raises(UserError, match=r"the map sweeps none of the parameters the targets move \(wave.0.celerity\)"):
        first_guess(folder, speed_only, "grid", PLUNGING, lines.append)


def test_a_search_that_spends_its_runs_gives_its_best_run_unmet():
    outcome, pairs, _ = solve(["breaker=plunging"], max_runs=1)  # the case's H = 0.24 m spills in the model
    (t, _), = pairs
    assert not outcome.reached and len(outcome.trials) == 1 and outcome.best.achieved[t] == "spilling"


def test_a_break_target_of_a_wave_that_never_breaks_is_refused():
    class Calm(Water):
        def response(self, values):
            return super().response(values) | {"break_x": None, "break_t": None}

    with pytest.raises(OutOfReach, match=r"the run at the start \(x_break = 2.5 m\) never overturns, so there is no "
                                         r"break to move"):  # fmt: skip
        solve(["break_x=3.0"], water=Calm(PLUNGING))


@pytest.mark.parametrize("texts, duration", [
    (["crest_height=0.07@x=1.5"], 1.0 / math.sqrt(9.81 * 0.2) * 1.25 + 0.3),  # 1 m past x_shoal at sqrt(g d)
    (["break_x=3.0"], 1.0 + 1.0),  # the force is cut at x_break = 2.5 m at t = 1 s; a second more to overturn
    (["break_t=2.5"], 3.0),  # a break asked for at 2.5 s needs the case's 3 s
    (["crest_speed=1.5", "break_x=3.0"], 2.0),  # a speed read up to the break that a target asks for
    (["crest_speed=1.5"], 3.0),  # else over the whole run
    (["crest_height=0.07"], 3.0),  # a peak over the whole run
])  # fmt: skip
def test_short_runs_last_as_long_as_their_targets_need(texts, duration):
    from gridwaves.calibrate.runs import needed_duration

    assert needed_duration(PLUNGING, parse_targets(texts, PLUNGING)) == pytest.approx(duration)


def test_targets_of_two_waves_move_each_wave_its_own_parameter():
    # the overtaking case: each hump follows its forcing at 0.9 c, slowed by a tenth of the
    # other's speed where both are held (the water they share)
    targets = parse_targets(['"slow high":crest_speed=0.5', "1:crest_speed=0.8"], OVERTAKING)
    pairs, _ = assign(targets, OVERTAKING, load_waves(OVERTAKING))
    assert [p.key for _, p in pairs] == ["wave.0.celerity", "wave.1.celerity"]

    def evaluate(points):
        out = []
        for values in points:
            c0, c1 = (values[p] for _, p in pairs)
            speeds = (round(0.9 * c0 - 0.1 * c1, 3), round(0.9 * c1 - 0.1 * c0, 3))
            out.append(Trial(dict(values), dict(zip(targets, speeds)), "model"))
        return out

    outcome = search(Problem(pairs, [], evaluate, parallel=3, max_runs=30))
    assert outcome.reached
    assert [outcome.best.achieved[t] for t in targets] == [pytest.approx(0.5, abs=0.015), pytest.approx(0.8, abs=0.024)]


def test_a_map_over_omega_guesses_the_celerity(tmp_path):
    from gridwaves.calibrate.first_guess import first_guess

    folder = response_map(tmp_path / "map", [0.001, 0.0015, 0.002], [1.0, 1.3, 1.45], "wave.0.omega", "crest_speed")
    pairs, _ = assign(parse_targets(["crest_speed=1.15"], PLUNGING), PLUNGING, load_waves(PLUNGING))
    (_, p), = first_guess(folder, pairs, "grid", PLUNGING, lambda line: None)
    # omega per omega_dt = 0.001 s: halfway between 1 and 1.5 m/s
    assert (p.key, p.start) == ("wave.0.celerity", pytest.approx(1.25))
