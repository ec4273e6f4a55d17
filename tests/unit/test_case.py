"""Case files: every shipped case validates, and broken ones fail with exit status 2 and
one message naming the file and the key, never a traceback."""

import subprocess
import sys
from pathlib import Path

import pytest

from gridwaves.case import load_case
from gridwaves.cli import main

CASES = Path(__file__).resolve().parents[2] / "cases"
BASE = (CASES / "plunging_2d.toml").read_text()


def broken(old, new):
    assert old in BASE, old
    return BASE.replace(old, new, 1)


BROKEN = {
    "unknown key": (broken("lambda_x = 1.0", "lamda_x = 1.0"), ["wave[0].lamda_x", "unknown key", "lambda_x"]),
    "wrong type": (broken("height = 0.24", 'height = "tall"'), ["wave[0].height", "number", "tall"]),
    "negative depth": (broken("level = 0.2 ", "level = -0.2 "), ["water.level", "greater than or equal to 0"]),
    "zero wave height": (broken("height = 0.24", "height = 0.0"), ["wave[0].height", "greater than 0"]),
    "wave depth negative": (broken("depth = 0.2 ", "depth = -0.1 "), ["wave[0].depth", "greater than 0"]),
    "block outside domain": (BASE + "\n[[block]]\nmin = [5.5, 0.0]\nmax = [6.5, 0.1]\n", ["block[0]", "outside the domain"]),
    "empty domain": (broken("cell_size = 0.01", "cell_size = 0.5"), ["domain", "cell_size", "at least 4"]),
    "cfl zero": (broken("cfl = 0.8", "cfl = 0.0"), ["time.cfl", "greater than 0"]),
    "omega without dt": (broken("omega_dt = 0.001", ""), ["wave[0]", "omega_dt"]),
    "both celerity and omega": (broken("omega = 0.002       #", "celerity = 2.0\nomega = 0.002       #"), ["wave[0]", "not both"]),
    "gauge outside": (broken("[[1.0], [2.0]", "[[7.0], [2.0]"), ["output.gauges[0]", "outside the domain"]),
    "width in 2D": (broken("length = 6.0", "length = 6.0\nwidth = 1.0"), ["domain", "width"]),
    "missing duration": (broken("duration = 3.0", ""), ["time.duration", "required"]),
    "unknown field": (broken('fields = ["eta"', 'fields = ["foam"'), ["output.fields[0]", "foam"]),
    "curve not increasing": (broken("[[0.0, 0.0], [0.3, 1.0]]", "[[0.3, 0.0], [0.1, 1.0]]"), ["curves", "increasing"]),
    "not toml": ("[domain\nlength = 3", ["not valid TOML"]),
    # issue 30: impossible values that used to run
    "boolean gravity": (broken("height = 0.6 ", "height = 0.6\ngravity = true "), ["domain.gravity", "got true"]),
    "boolean integer": (broken("seed = 1", "seed = true"), ["seed", "integer", "got true"]),
    "celerity 0": (broken("omega_dt = 0.001", "celerity = 0.0\n#").replace("omega = 0.002", "#"),
                   ["wave[0]", "celerity: must not be 0"]),
    "omega 0": (broken("omega = 0.002       #", "omega = 0.0 #"), ["wave[0]", "omega: must not be 0"]),
    "wave deeper than the tank": (broken("depth = 0.2 ", "depth = 50.0 "), ["wave[0].depth", "deeper than the domain"]),
    "direction 1e300": (broken("x_break = 2.5", "x_break = 2.5\ndirection = 1e300"), ["wave[0].direction", "360"]),
    "negative lambda_z": (broken("lambda_z = 32.5", "lambda_z = -1.0"), ["wave[0].lambda_z", "greater than or equal to 0"]),
    "level at the top": (broken("level = 0.2 ", "level = 0.6 "), ["water.level", "not below the domain top"]),
    "min_dt above max_dt": (broken("max_dt = 0.005", "max_dt = 0.005\nmin_dt = 0.01"), ["time", "min_dt", "above max_dt"]),
    "solitary without still water": (broken("level = 0.2 ", "level = 0.0 ") + "\n[[solitary]]\nheight = 0.05\nx = 1.0\n",
                                     ["solitary[0]", "no still water under the crest"]),  # fmt: skip
    "solitary outside": (BASE + "\n[[solitary]]\nheight = 0.05\nx = 9.0\n", ["solitary[0].x", "outside the domain"]),
    "too many cells": (broken("cell_size = 0.01", "cell_size = 0.000001"), ["cell_size", "more than the 2,147,483,647"]),
    "table for a list": (BASE + "\n[block]\nmin = [1.0, 0.0]\nmax = [2.0, 0.1]\n", ["block", "write [[block]], not [block]"]),
}


@pytest.mark.parametrize("name", sorted(BROKEN))
def test_broken_case_fails_with_exit_2_naming_the_key(name, tmp_path, capsys):
    text, needles = BROKEN[name]
    path = tmp_path / "bad.toml"
    path.write_text(text)
    status = main(["check", str(path)])
    err = capsys.readouterr().err
    assert status == 2
    assert str(path) in err
    for needle in needles:
        assert needle in err, f"{needle!r} not in {err!r}"
    assert "Traceback" not in err


def test_missing_case_file(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nope.toml")]) == 2
    assert "nope.toml not found" in capsys.readouterr().err


def test_bad_override_names_the_key(capsys):
    assert main(["check", str(CASES / "plunging_2d.toml"), "--set", "wave.0.height=-1"]) == 2
    assert "wave[0].height" in capsys.readouterr().err
    assert main(["check", str(CASES / "plunging_2d.toml"), "--set", "wave.3.height=1"]) == 2
    assert "no entry 3" in capsys.readouterr().err


def test_override_changes_the_case():
    case = load_case(CASES / "plunging_2d.toml", ["wave.0.height=0.3", "domain.cell_size=0.02"])
    assert case.spec.wave[0].height == 0.3
    assert case.spec.domain.shape == (300, 1, 30)


def test_command_line_error_has_no_traceback(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(BROKEN["unknown key"][0])
    proc = subprocess.run([sys.executable, "-m", "gridwaves", "check", str(path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and "lamda_x" in proc.stderr


@pytest.mark.parametrize("path", sorted(p for p in CASES.glob("**/*.toml") if "sweeps" not in p.relative_to(CASES).parts),
                         ids=lambda p: p.name)  # fmt: skip
def test_every_shipped_case_validates_and_round_trips(path, capsys):
    assert main(["check", str(path)]) == 0
    case = load_case(path)
    from gridwaves.case import case_from_toml

    again = case_from_toml(case.to_toml())
    assert again.spec == case.spec


def test_break_time_resolves_to_the_crest_position(tmp_path):
    from gridwaves.waves import load_waves

    path = tmp_path / "break_time.toml"
    path.write_text(broken("x_break = 2.5       # m", "break_time = 0.75"))
    case = load_case(path)
    (wave,) = load_waves(case)
    assert wave.x_break == pytest.approx(0.5 + 2.0 * 0.75)
    assert wave.breaking_time() == pytest.approx(0.75)


def test_case_format_doc_is_generated_from_the_schema():
    from gridwaves.case import schema_markdown

    doc = (CASES.parent / "docs" / "case_format.md").read_text()
    assert doc.strip() == schema_markdown().strip(), "run: gridwaves schema > docs/case_format.md"


def test_case_file_encodings_and_folders(tmp_path, capsys):
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + BASE.encode())
    assert main(["check", str(bom)]) == 0  # a UTF-8 byte-order mark is harmless
    utf16 = tmp_path / "utf16.toml"
    utf16.write_text(BASE, encoding="utf-16")
    assert main(["check", str(utf16)]) == 2
    assert "is UTF-16 text" in capsys.readouterr().err
    latin = tmp_path / "latin.toml"
    latin.write_bytes(BASE.replace("Plunging", "Plong\xe9e").encode("latin-1"))
    assert main(["check", str(latin)]) == 2
    assert "is not UTF-8 text" in capsys.readouterr().err
    assert main(["check", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_set_reads_no_boolean_as_a_number(capsys):
    assert main(["check", str(CASES / "plunging_2d.toml"), "--set", "domain.cell_size=true"]) == 2
    assert "domain.cell_size: Input should be a valid number (got true)" in capsys.readouterr().err


WARNED = {
    "water inside a block": (BASE + "\n[[column]]\nmin = [1.0, 0.0]\nmax = [1.5, 0.4]\n"
                             "\n[[block]]\nmin = [1.2, 0.0]\nmax = [1.4, 0.5]\n", "column[0]: overlaps block[0]"),
    "bed above the water": (BASE + "\n[bed]\nprofile = [[0.0, 0.3]]\n", "water.level: the bed is at or above the water"),
    "block filling the tank": (BASE + "\n[[block]]\nmin = [0.0, 0.0]\nmax = [6.0, 0.6]\n", "block[0]: fills the whole domain"),
    "x_break before x_shoal": (broken("x_break = 2.5", "x_break = 0.2"), "wave[0].x_break: 0.2 m lies behind x_shoal"),
    "wave after the end": (broken("x_break = 2.5", "x_break = 2.5\nstart_time = 5.0"), "wave[0].start_time: 5.0 s"),
    "gauge in a block": (broken("[[1.0], [2.0]", "[[1.3], [2.0]") + "\n[[block]]\nmin = [1.2, 0.0]\nmax = [1.4, 0.5]\n",
                         "output.gauges[0]: [1.3] is inside a solid"),  # fmt: skip
}  # fmt: skip


@pytest.mark.parametrize("name", sorted(WARNED))
def test_a_case_that_does_nothing_useful_is_warned_about(name, tmp_path, capsys):
    text, needle = WARNED[name]
    path = tmp_path / "useless.toml"
    path.write_text(text)
    assert main(["check", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"warning: {needle}" in out, out


@pytest.mark.parametrize("path", sorted(CASES.glob("*.toml")), ids=lambda p: p.stem)
def test_no_shipped_case_is_warned_about(path, capsys):
    assert main(["check", str(path)]) == 0
    assert "warning:" not in capsys.readouterr().out


def test_a_huge_grid_is_refused_or_estimated_at_once(capsys):
    import time

    began = time.perf_counter()
    # 3D at 3.2 mm: 1.9e9 cells, valid, about 74 GiB for the grid backend with full FLIP; the
    # water is 78 cells deep there, so auto turns the narrow band on and its particles need less
    estimates = {}
    for band in ("off", "auto"):
        case = ["--set", "domain.cell_size=0.0032", "--set", f'grid.narrow_band="{band}"']
        assert main(["check", str(CASES / "blocks_3d.toml"), *case]) == 0
        line = next(x for x in capsys.readouterr().out.splitlines() if x.strip().startswith("memory"))
        estimates[band] = float(line.split("about")[1].split("GiB")[0])
    assert 70 < estimates["off"] < 80
    assert estimates["auto"] < 0.7 * estimates["off"]
    # 3D at 0.4 mm: 9.4e10 cells (about 20 TB), past what the solvers can index
    assert main(["check", str(CASES / "blocks_3d.toml"), "--set", "domain.cell_size=0.0004"]) == 2
    assert "93,750,000,000 cells" in capsys.readouterr().err
    assert time.perf_counter() - began < 2.0
