"""Sweep files: expansion into members, zipped groups, shared runs, and every user error."""

import pytest

from gridwaves.errors import UserError
from gridwaves.sweep.spec import load_sweep
from tests.conftest import CASES

PLUNGING = (CASES / "plunging_2d.toml").as_posix()


def sweep_file(tmp_path, body, case=PLUNGING, name="s.toml"):
    path = tmp_path / name
    path.write_text((f'case = "{case}"\n' if case else "") + body)
    return path


def error_of(tmp_path, body, **kw):
    with pytest.raises(UserError) as info:
        load_sweep(sweep_file(tmp_path, body, **kw))
    return str(info.value)


def test_product_of_axes_with_backend_axis(tmp_path):
    spec = load_sweep(sweep_file(tmp_path, """
[set]
"time.duration" = 1.0
[[axis]]
key = "wave.0.height"
values = [0.12, 0.24, 0.36]
[[axis]]
key = "backend"
values = ["grid", "sph"]
"""))
    assert [a.name for a in spec.axes] == ["wave.0.height", "backend"]
    assert spec.shape == (3, 2)
    assert len(spec.members) == 6 and len(spec.unique_members()) == 6
    m = spec.members[3]  # C order: height index 1, backend index 1
    assert m.index == (1, 1) and m.parameters == {"wave.0.height": 0.24, "backend": "sph"}
    assert m.backend == "sph" and m.case.spec.wave[0].height == 0.24
    assert m.case.spec.time.duration == 1.0
    assert m.stem == f"plunging_2d_sph_{m.id}"


def test_backend_is_a_dimension_even_when_not_swept(tmp_path):
    spec = load_sweep(sweep_file(tmp_path, """
backend = "sph"
[[axis]]
key = "domain.cell_size"
values = [0.02, 0.01]
"""))
    assert [a.name for a in spec.axes] == ["domain.cell_size", "backend"]
    assert {m.backend for m in spec.members} == {"sph"}


def test_zipped_group_advances_together(tmp_path):
    spec = load_sweep(sweep_file(tmp_path, """
[[axis]]
name = "resolution"
zip = { "domain.cell_size" = [0.02, 0.01], "time.max_dt" = [0.004, 0.002] }
[[axis]]
key = "time.cfl"
values = [0.4, 0.8]
"""))
    res = spec.axes[0]
    assert res.name == "resolution" and res.keys == ("domain.cell_size", "time.max_dt") and res.labels == (0, 1)
    pairs = {(m.case.spec.domain.cell_size, m.case.spec.time.max_dt) for m in spec.members}
    assert pairs == {(0.02, 0.004), (0.01, 0.002)}
    assert len(spec.members) == 4


def test_zipped_group_named_after_a_key_is_labelled_by_it(tmp_path):
    spec = load_sweep(sweep_file(tmp_path, """
[[axis]]
name = "domain.cell_size"
zip.domain.cell_size = [0.02, 0.01]
zip.sph.spacing = [0.01, 0.005]
"""))
    assert spec.axes[0].labels == (0.02, 0.01)
    assert spec.members[1].case.spec.sph.spacing == 0.005


def test_settings_a_backend_ignores_share_one_run(tmp_path):
    spec = load_sweep(sweep_file(tmp_path, """
[[axis]]
key = "grid.flip_ratio"
values = [0.9, 0.97]
[[axis]]
key = "backend"
values = ["grid", "sph"]
"""))
    ids = {(m.parameters["grid.flip_ratio"], m.backend): m.id for m in spec.members}
    assert ids[(0.9, "sph")] == ids[(0.97, "sph")]
    assert ids[(0.9, "grid")] != ids[(0.97, "grid")]
    assert len(spec.unique_members()) == 3


def test_member_ids_do_not_depend_on_how_a_value_is_reached(tmp_path):
    """The same run spelled through [set] or through an axis has the same id, so a resumed sweep finds it."""
    a = load_sweep(sweep_file(tmp_path, '[set]\n"wave.0.height" = 0.3\n[[axis]]\nkey = "time.cfl"\nvalues = [0.5]\n'))
    b = load_sweep(sweep_file(tmp_path, '[set]\n"time.cfl" = 0.5\n[[axis]]\nkey = "wave.0.height"\nvalues = [0.3]\n',
                              name="t.toml"))
    assert a.members[0].id == b.members[0].id


@pytest.mark.parametrize("body, words", [
    ('[[axis]]\nkey = "domain.cell_size"\nvalues = [0.02]\ncolour = "red"\n', ["axis 0", "unknown key colour"]),
    ('[[axis]]\nkey = "domain.cellsize"\nvalues = [0.02]\n', ["domain.cellsize", "did you mean 'domain.cell_size'"]),
    ('[[axis]]\nkey = "wave.3.height"\nvalues = [0.2]\n', ["wave.3.height", "numbered from 0"]),
    ('[[axis]]\nkey = "wave.height"\nvalues = [0.2]\n', ["wave is a list", "wave.0"]),
    ('[[axis]]\nkey = "domain"\nvalues = [0.2]\n', ["'domain' is a table", "cell_size"]),
    ('[[axis]]\nkey = "domain.cell_size"\nvalues = []\n', ["axis 0", "empty"]),
    ('[[axis]]\nkey = "domain.cell_size"\nvalues = 0.02\n', ["must be a list"]),
    ('[[axis]]\nkey = "domain.cell_size"\nvalues = [0.02, 0.02]\n', ["appears twice"]),
    ('[[axis]]\nkey = "grid.narrow_band"\nvalues = ["on", 1]\n', ["mix"]),
    ('[[axis]]\nkey = "output.gauges"\nvalues = [[[1.0]]]\n', ["numbers, strings or booleans", "[set]"]),
    ('[[axis]]\nkey = "backend"\nvalues = ["grid", "vof"]\n', ["'vof' is not a backend", "grid, sph"]),
    ('[[axis]]\nname = "r"\nzip = { "domain.cell_size" = [0.02, 0.01], "time.max_dt" = [0.004] }\n',
     ["different lengths", "domain.cell_size: 2", "time.max_dt: 1"]),
    ('[[axis]]\nzip = { "domain.cell_size" = [0.02] }\n', ["needs a name"]),
    ('[[axis]]\nkey = "domain.cell_size"\n', ["missing values"]),
    ('[[axis]]\nkey = "time.cfl"\nvalues = [0.5]\n[[axis]]\nkey = "time.cfl"\nvalues = [0.8]\n',
     ["'time.cfl' is in axes 0 and 1"]),
    ('[set]\n"time.cfl" = 0.5\n[[axis]]\nkey = "time.cfl"\nvalues = [0.8]\n', ["both in [set] and axis 0"]),
    ('[set]\n"time.duraton" = 1.0\n[[axis]]\nkey = "time.cfl"\nvalues = [0.8]\n', ["[set]", "time.duraton"]),
    ('[[axis]]\nname = "status"\nkey = "time.cfl"\nvalues = [0.8]\n', ["'status' is taken"]),
    ("", ["no [[axis]]"]),
    ('device = "tpu"\n[[axis]]\nkey = "time.cfl"\nvalues = [0.8]\n', ["device 'tpu'", "auto, cpu, cuda"]),
    ('timeout = -1\n[[axis]]\nkey = "time.cfl"\nvalues = [0.8]\n', ["timeout"]),
    ('workers_per_gpu = 0\n[[axis]]\nkey = "time.cfl"\nvalues = [0.8]\n', ["workers_per_gpu"]),
    ('axes = []\n', ["unknown key axes", "did you mean 'axis'"]),
    # every member's case is validated before anything runs, and the message names the member
    ('[[axis]]\nkey = "domain.cell_size"\nvalues = [0.01, 0.2]\n', ["member domain.cell_size=0.2", "at least 4"]),
    ('[set]\n"output.fields" = ["h"]\n[[axis]]\nkey = "time.cfl"\nvalues = [0.8]\n', ["keep 'eta'"]),
])  # fmt: skip
def test_bad_sweep_files_name_what_to_fix(tmp_path, body, words):
    message = error_of(tmp_path, body)
    assert "sweep file" in message and str(tmp_path / "s.toml") in message
    for w in words:
        assert w in message, message


def test_missing_base_case_and_missing_file(tmp_path):
    message = error_of(tmp_path, '[[axis]]\nkey = "time.cfl"\nvalues = [0.8]\n', case="nowhere/plunge.toml")
    assert "base case nowhere/plunge.toml not found" in message and "relative to the sweep file" in message
    assert "missing case" in error_of(tmp_path, '[[axis]]\nkey = "time.cfl"\nvalues = [0.8]\n', case=None)
    with pytest.raises(UserError, match="sweep file .*absent.toml not found"):
        load_sweep(tmp_path / "absent.toml")
    with pytest.raises(UserError, match="not valid TOML"):
        load_sweep(sweep_file(tmp_path, "[[axis]\n"))


def test_base_case_path_is_relative_to_the_sweep_file(tmp_path):
    (tmp_path / "cases").mkdir()
    (tmp_path / "cases" / "plunge.toml").write_text((CASES / "plunging_2d.toml").read_text())
    (tmp_path / "sweeps").mkdir()
    spec = load_sweep(sweep_file(tmp_path / "sweeps", '[[axis]]\nkey = "time.cfl"\nvalues = [0.8]\n',
                                 case="../cases/plunge.toml"))  # fmt: skip
    assert spec.case_path == (tmp_path / "cases" / "plunge.toml").resolve()
    assert spec.members[0].case.name == "plunge"


@pytest.mark.parametrize("name, shape, members", [
    ("dam_break_resolution", (4, 2), 8),
    ("plunging_resolution", (4, 2), 8),
    ("stability_height_speed", (6, 5, 2), 60),
    ("stability_cfl", (7, 3, 2), 42),
    ("response_2d", (5, 4, 2), 40),
    ("response_convergence_2d", (3, 2, 3, 2), 36),
    ("response_lambda_2d", (4, 3, 2), 24),
    ("response_omega_2d", (7, 2), 14),
    ("response_omega_beach_2d", (7, 2), 14),
])  # fmt: skip
def test_shipped_sweep_files_expand_to_valid_members(name, shape, members):
    spec = load_sweep(CASES / "sweeps" / f"{name}.toml")
    assert spec.name == name and spec.shape == shape
    assert len(spec.unique_members()) == members  # no two cells are the same run
    assert {m.backend for m in spec.members} == {"grid", "sph"}


def test_command_line_overrides_replace_the_files_set_but_not_an_axis(tmp_path):
    body = """
[set]
"time.duration" = 1.0
[[axis]]
key = "wave.0.height"
values = [0.12, 0.24]
"""
    path = sweep_file(tmp_path, body)
    spec = load_sweep(path, ["time.duration=0.5", "domain.cell_size=0.04"])
    assert {m.case.spec.time.duration for m in spec.members} == {0.5}
    assert {m.case.spec.domain.cell_size for m in spec.members} == {0.04}
    # another size is another run: the member ids change with it
    assert {m.id for m in spec.members}.isdisjoint(m.id for m in load_sweep(path).members)
    with pytest.raises(UserError, match="axis 0 .* sweeps this key"):
        load_sweep(path, ["wave.0.height=0.3"])
    with pytest.raises(UserError, match="--set domain.cell_sise"):
        load_sweep(path, ["domain.cell_sise=0.04"])
