"""Fuzzing the input surface: whatever a user hands gridwaves, it answers 0 or 2, never 1.

Hypothesis mutates the shipped cases (values replaced by neighbours, by numbers of every
size, booleans, strings, lists and tables; keys removed and added; the text mangled byte
by byte), ``--set`` values, checkpoints and output files given to ``compare``. Each goes
through the command line's ``main()`` in this process: exit 0 or 2, never 1 (a bug), no
traceback, and ``check`` answers within a second. GRIDWAVES_FUZZ_SCALE multiplies the
number of examples (1 in CI: 1,190 inputs, under a minute on two cores).
"""

import contextlib
import io
import os
import time
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gridwaves.case import load_case
from gridwaves.checkpoint import checkpoint_path
from gridwaves.cli import main
from gridwaves.synthetic import solitary_surface, write_run

CASES = Path(__file__).resolve().parents[2] / "cases"
SCALE = float(os.environ.get("GRIDWAVES_FUZZ_SCALE", "1"))
# the shipped cases at coarse cells, so that a check of one takes milliseconds
SEEDS = {"dam_break_2d": 0.02, "plunging_2d": 0.05, "solitary_2d": 0.05, "blocks_3d": 0.15, "oblique_3d": 0.15}


def fuzz_settings(examples):
    return settings(max_examples=max(1, int(examples * SCALE)), deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture,
                                           HealthCheck.data_too_large])  # fmt: skip


def seed_tables():
    out = {}
    for name, cell in SEEDS.items():
        raw = tomllib.loads((CASES / f"{name}.toml").read_text())
        raw["domain"]["cell_size"] = cell
        out[name] = raw
    return out


SEED_TABLES = seed_tables()


def leaves(node, path=()):
    """Every (path, value) of a parsed TOML document, tables and lists included."""
    yield path, node
    if isinstance(node, dict):
        for k, v in node.items():
            yield from leaves(v, (*path, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from leaves(v, (*path, i))


def replaced(node, path, value):
    """A copy of ``node`` with the entry at ``path`` replaced by ``value`` (or removed when value is ...)."""
    if not path:
        return value
    head, rest = path[0], path[1:]
    if isinstance(node, dict):
        out = dict(node)
        if rest or value is not ...:
            out[head] = replaced(node.get(head, {}), rest, value)
        else:
            del out[head]
        return out
    out = list(node)
    if rest or value is not ...:
        out[head] = replaced(node[head], rest, value)
    else:
        del out[head]
    return out


numbers = st.one_of(st.integers(-(2**70), 2**70), st.floats(allow_nan=True, allow_infinity=True),
                    st.sampled_from([0, -1, 1, 0.0, -0.0, 1e-300, 1e300, 2**31, 2**63 - 1]))  # fmt: skip
values = st.recursive(
    st.one_of(numbers, st.booleans(), st.text(max_size=8), st.sampled_from(["grid", "sph", "x_max", "eta"])),
    lambda inner: st.one_of(st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=3)),
    max_leaves=8,
)


@st.composite
def mutated_cases(draw):
    """A shipped case with one to four mutations."""
    doc = SEED_TABLES[draw(st.sampled_from(sorted(SEED_TABLES)))]
    for _ in range(draw(st.integers(1, 4))):
        spots = list(leaves(doc))
        path, old = draw(st.sampled_from(spots))
        op = draw(st.sampled_from(["near", "value", "remove", "add"] if path else ["add"]))
        if op == "near" and isinstance(old, (int, float)) and not isinstance(old, bool):
            factor = draw(st.sampled_from([0, -1, 1e-6, 1e-3, 0.5, 0.99, 1.01, 2, 10, 1e3, 1e6]))
            doc = replaced(doc, path, type(old)(old * factor) if isinstance(old, float) else int(old * factor))
        elif op == "remove":
            doc = replaced(doc, path, ...)
        elif op == "add" and isinstance(old, dict):
            key = draw(st.one_of(st.sampled_from(["block", "column", "solitary", "wave", "sponge", "gauges",
                                                  "x_break", "start_time", "depth", "spacing"]), st.text(max_size=6)))
            doc = replaced(doc, (*path, key), draw(values))
        else:
            doc = replaced(doc, path, draw(values))
    return doc


class Outcome:
    """Runs ``main(argv)`` here, capturing what it prints."""

    def __init__(self, argv):
        out, err = io.StringIO(), io.StringIO()
        began = time.perf_counter()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                self.status = main([str(a) for a in argv])
            except SystemExit as exc:  # argparse's own errors exit 2
                self.status = exc.code
        self.seconds = time.perf_counter() - began
        self.out, self.err = out.getvalue(), err.getvalue()

    def check(self, limit=None):
        assert self.status in (0, 2), f"exit {self.status}:\n{self.err[-3000:]}"
        assert "Traceback" not in self.err, self.err[-3000:]
        if limit is not None:
            assert self.seconds < limit, f"{self.seconds:.2f} s"


@fuzz_settings(400)
@given(doc=mutated_cases())
def test_mutated_case_files(tmp_path_factory, doc):
    try:
        text = tomli_w.dumps(doc)
    except (TypeError, ValueError):
        return  # not expressible in TOML, so no file can hold it
    path = tmp_path_factory.mktemp("case") / "case.toml"
    path.write_text(text)
    Outcome(["check", path]).check(limit=1.0)


def set_up_as_run_does(case, folder):
    """What ``run`` does with a case before its solver steps, on the host: the waves, the
    memory estimate, the output file's header and the SPH seeding (the grid seeds alike)."""
    from gridwaves.grid import estimate_memory
    from gridwaves.output.netcdf import NetCDFWriter
    from gridwaves.sph.seeding import seed_fluid
    from gridwaves.waves import load_waves

    load_waves(case)
    estimate_memory(case)
    dom = case.spec.domain
    if np.prod(dom.shape) <= 200_000:
        NetCDFWriter(folder / "header.nc", case, "grid", "cpu", case.spec.output.fields)
    spacing = case.spec.sph.spacing or dom.cell_size / 2
    # seeding samples the whole domain's lattice, whatever the water's share of it
    if np.prod([extent / spacing for extent in dom.extents().values()]) <= 200_000:
        seed_fluid(case, spacing)


@fuzz_settings(200)
@given(doc=mutated_cases())
def test_mutated_cases_that_check_cleanly_set_up_for_a_run(tmp_path_factory, doc):
    from gridwaves.case import Case, validate_raw
    from gridwaves.errors import UserError

    try:
        case = Case(validate_raw(tomllib.loads(tomli_w.dumps(doc))), None, doc)
    except (UserError, TypeError, ValueError):
        return  # refused (or not TOML): test_mutated_case_files covers those
    try:
        set_up_as_run_does(case, tmp_path_factory.mktemp("setup"))
    except UserError:
        pass  # a clear refusal is a good outcome


@fuzz_settings(200)
@given(name=st.sampled_from(sorted(SEEDS)), data=st.data())
def test_mangled_case_text(tmp_path_factory, name, data):
    text = bytearray(tomli_w.dumps(SEED_TABLES[name]).encode())
    for _ in range(data.draw(st.integers(1, 6))):
        at = data.draw(st.integers(0, len(text) - 1))
        op = data.draw(st.sampled_from(["flip", "delete", "insert", "cut"]))
        if op == "flip":
            text[at] ^= 1 << data.draw(st.integers(0, 7))
        elif op == "delete":
            del text[at]
        elif op == "insert":
            text[at:at] = data.draw(st.sampled_from([b"[", b"]", b"=", b'"', b"\n", b"\x00", b"\xff", b"#", b"[[x]]\n"]))
        else:
            del text[at:]
        if not text:
            break
    path = tmp_path_factory.mktemp("mangled") / "case.toml"
    path.write_bytes(bytes(text))
    Outcome(["check", path]).check(limit=1.0)


@fuzz_settings(300)
@given(name=st.sampled_from(sorted(SEEDS)), data=st.data())
def test_set_values(name, data):
    spots = [p for p, _ in leaves(SEED_TABLES[name]) if p]
    path = data.draw(st.sampled_from(spots))
    key = ".".join(str(p) for p in path)
    key = data.draw(st.sampled_from([key, key + ".x", key.rsplit(".", 1)[0] + ".9", "", ".", "a..b", key + "=1"]))
    raw = data.draw(st.one_of(st.text(max_size=12), st.sampled_from(["true", "nan", "inf", "-1", "1e999", "[1, 2]",
                                                                     "{a = 1}", '"x"', "[[1.0], [2.0]]", "0"])))
    Outcome(["check", CASES / f"{name}.toml", "--set", f"domain.cell_size={SEEDS[name]}",
             "--set", f"{key}={raw}"]).check(limit=1.0)  # fmt: skip


# ---- files written by runs -------------------------------------------------------------

SMALL = ["time.duration=0.04", "output.interval=0.02", 'output.fields=["eta", "h"]', "domain.cell_size=0.05"]


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    """A run's output file and checkpoint, made by the real writer and loop on a prescribed surface."""
    folder = tmp_path_factory.mktemp("written")
    out = folder / "run.nc"
    case = load_case(CASES / "plunging_2d.toml", SMALL)
    write_run(out, case, solitary_surface(0.2, 0.08, 0.2, 1.3, 1.2), checkpoint=checkpoint_path(out),
              checkpoint_every=1)  # fmt: skip
    return out, checkpoint_path(out)


def mangled_copy(source, target, draw):
    """``target``, written with the bytes of ``source`` flipped, zeroed and cut at random."""
    data = bytearray(source.read_bytes())
    for _ in range(draw(st.integers(1, 8))):
        at = draw(st.integers(0, len(data) - 1))
        op = draw(st.sampled_from(["flip", "flip", "zero", "cut"]))
        if op == "flip":
            data[at] ^= 1 << draw(st.integers(0, 7))
        elif op == "zero":
            data[at : at + draw(st.integers(1, 512))] = bytes(min(512, len(data) - at))[: len(data[at : at + 512])]
        else:
            del data[at:]
            break
    target.write_bytes(bytes(data))
    return target


@fuzz_settings(60)
@given(data=st.data())
def test_mangled_checkpoints(written, tmp_path_factory, data):
    out, checkpoint = written
    folder = tmp_path_factory.mktemp("resume")
    bad = mangled_copy(checkpoint, folder / "bad.checkpoint.npz", data.draw)
    target = folder / "run.nc"
    target.write_bytes(out.read_bytes())
    # another duration than the checkpoint's: a checkpoint that still loads is refused as
    # another case's, before any solver is built
    sets = [a for s in [*SMALL[:-1], "time.duration=0.06", SMALL[-1]] for a in ("--set", s)]
    Outcome(["run", CASES / "plunging_2d.toml", *sets, "--device", "cpu", "--no-preview", "--out", target,
             "--resume", bad]).check()  # fmt: skip


@fuzz_settings(30)
@given(data=st.data())
def test_mangled_files_given_to_compare(written, tmp_path_factory, data):
    out, _ = written
    folder = tmp_path_factory.mktemp("compare")
    bad = mangled_copy(out, folder / "bad.nc", data.draw)
    first = data.draw(st.booleans())
    Outcome(["compare", *((bad, out) if first else (out, bad)), "--out", folder / "cmp"]).check()


def test_the_seeds_are_valid():
    """The fuzzing starts from cases that check cleanly, so mutations are what it tests."""
    for name, doc in SEED_TABLES.items():
        path = Path(os.environ.get("TMPDIR", "/tmp")) / f"fuzz_seed_{os.getpid()}_{name}.toml"
        path.write_text(tomli_w.dumps(doc))
        try:
            result = Outcome(["check", path])
        finally:
            path.unlink()
        assert result.status == 0, result.err
        assert np.isfinite(result.seconds)
