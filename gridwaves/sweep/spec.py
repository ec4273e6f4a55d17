"""Sweep files: a base case, fixed overrides and parameter axes, expanded into members.

A sweep file (TOML, see docs/sweeps.md) names a base case, optional fixed overrides
(``[set]``) and a list of ``[[axis]]`` tables. An axis is one case key path with a list
of values, or a zipped group of key paths whose value lists advance together.
``backend`` may be an axis key. The members are the Cartesian product of the axes.

Everything is checked before anything runs: unknown keys, key paths the case does not
have, empty or mixed value lists, and every member's case (validated as ``gridwaves
run`` would). Each problem is one ``UserError`` naming the sweep file and what to fix.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import itertools
import json
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ..case import Case, apply_override, parse_override, validate_raw
from ..errors import UserError
from ..solvers import BACKENDS
BACKEND_KEY = "backend"
DEVICES = ("auto", "cpu", "cuda")
TOP_KEYS = ("case", "name", "description", "backend", "device", "timeout", "workers_per_gpu", "set", "axis")
AXIS_KEYS = ("key", "values", "name", "zip")
# names the summary dataset uses for its own variables; an axis may not take them
RESERVED_NAMES = ("status", "status_code", "reason", "member", "file", "device", "gpu", "worker", "host",
                  "wall_clock", "simulated_time", "duration", "steps", "wall_per_simulated_second",
                  "breaking_onset_time", "breaking_onset_x", "unstable_time", "crest_speed", "crest_height",
                  "break_t", "break_x", "overturned_extent", "runup", "breaker_type")  # fmt: skip


@dataclass(frozen=True)
class Axis:
    """One dimension of the sweep.

    Attributes:
        name: the dimension's name in the summary dataset.
        keys: the case key paths (or ``backend``) it sets, one or more (a zipped group).
        values: per key, its value list; all lists have the same length.
    """

    name: str
    keys: tuple[str, ...]
    values: tuple[tuple, ...]

    @property
    def size(self):
        return len(self.values[0])

    @property
    def labels(self):
        """Values that label the dimension: the key's own when ``name`` is one of the keys, else 0..n-1."""
        if self.name in self.keys:
            return self.values[self.keys.index(self.name)]
        return tuple(range(self.size))

    def point(self, i):
        """The key -> value settings of entry ``i``."""
        return {k: v[i] for k, v in zip(self.keys, self.values)}


@dataclass(frozen=True)
class Member:
    """One run of the sweep.

    Attributes:
        id: hash of the backend and the resolved case (without the other backend's table):
            equal ids are the same run, so cells that differ only in a setting the backend
            ignores share one run.
        index: position along each axis of the sweep.
        parameters: key -> value of every axis at this position (``backend`` included).
        backend: ``grid`` or ``sph``.
        case: the validated case with the fixed and axis overrides applied.
    """

    id: str
    index: tuple[int, ...]
    parameters: dict
    backend: str
    case: Case

    @property
    def stem(self):
        """File name stem of the member's files: <case>_<backend>_<id>."""
        return f"{self.case.name}_{self.backend}_{self.id}"

    @property
    def label(self):
        return ", ".join(f"{k}={_show(v)}" for k, v in self.parameters.items())


@dataclass(frozen=True)
class SweepSpec:
    """A parsed and checked sweep file.

    Attributes:
        path: the sweep file.
        text: its contents (kept in the summary).
        name: the sweep's name (default: the file's stem).
        description: free text.
        case_path: the base case file (absolute).
        device: ``auto``, ``cpu`` or ``cuda``.
        timeout: wall-clock limit of one member (s), or None.
        workers_per_gpu: local-cluster workers sharing each GPU.
        fixed: (key, value) overrides applied to every member before the axes.
        axes: the dimensions, ``backend`` always among them (length 1 when not swept).
        members: one per cell of the product, in C order of ``axes``.
    """

    path: Path
    text: str
    name: str
    description: str
    case_path: Path
    device: str
    timeout: float | None
    workers_per_gpu: int
    fixed: tuple[tuple[str, object], ...]
    axes: tuple[Axis, ...]
    members: tuple[Member, ...]

    @property
    def shape(self):
        return tuple(a.size for a in self.axes)

    def unique_members(self):
        """Members with distinct ids, first occurrence kept, in sweep order."""
        seen = {}
        for m in self.members:
            seen.setdefault(m.id, m)
        return list(seen.values())


def _show(value):
    return f"{value:g}" if isinstance(value, float) else str(value)


def _kind(value):
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "string"
    return None


def _split(key):
    return [int(p) if p.isdigit() else p for p in key.split(".")]


def check_key_path(tree, key, where):
    """Raise ``UserError`` unless dotted ``key`` names a value of the resolved case ``tree``.

    Args:
        tree: the resolved case as nested dicts and lists (``spec.model_dump()``).
        key: dotted path, numbers for list entries (``wave.0.height``).
        where: what to name in the message (``sweep file S: axis 2``).
    """
    node, done = tree, []
    for part in _split(key):
        at = ".".join(map(str, done)) or "the top level"
        if isinstance(node, (list, tuple)):
            if not isinstance(part, int):
                raise UserError(f"{where}: key '{key}': {at} is a list; give an entry number, e.g. {at}.0")
            if part >= len(node):
                n = len(node)
                raise UserError(f"{where}: key '{key}': the base case has {n} {'entry' if n == 1 else 'entries'} "
                                f"in {at}, numbered from 0")  # fmt: skip
        elif isinstance(node, dict):
            if part not in node:
                names = sorted(str(k) for k in node)
                close = difflib.get_close_matches(str(part), names, n=1)
                hint = f"; did you mean '{'.'.join(map(str, [*done, close[0]]))}'?" if close else ""
                raise UserError(f"{where}: key '{key}' is not a case key ({at} has {', '.join(names)}){hint}")
        else:
            raise UserError(f"{where}: key '{key}': {at} is a value, not a table")
        node = node[part]
        done.append(part)
    if isinstance(node, dict):
        raise UserError(f"{where}: key '{key}' is a table; name one of its values ({', '.join(sorted(node))})")


def _flatten(table, prefix=""):
    """Dotted key -> value for a TOML table whose keys may be dotted or nested."""
    out = {}
    for k, v in table.items():
        key = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.update(_flatten(v, key))
        else:
            out[key] = v
    return out


def _value_list(values, where):
    if not isinstance(values, list):
        raise UserError(f"{where}: values must be a list, e.g. values = [0.01, 0.005] (got {values!r})")
    if not values:
        raise UserError(f"{where}: the value list is empty; give at least one value")
    kinds = {_kind(v) for v in values}
    if None in kinds:
        bad = next(v for v in values if _kind(v) is None)
        raise UserError(f"{where}: values must be numbers, strings or booleans (got {bad!r}); "
                        "lists and tables go in [set], which every member shares")  # fmt: skip
    if len(kinds) > 1:
        mixed = " and ".join(k + "s" for k in sorted(kinds))
        raise UserError(f"{where}: values mix {mixed} ({values!r}); use one kind")
    for a, b in itertools.combinations(values, 2):
        if a == b:
            raise UserError(f"{where}: value {_show(a)} appears twice")
    if kinds == {"number"} and not all(math.isfinite(v) for v in values):
        raise UserError(f"{where}: values must be finite numbers (got {values!r})")
    return tuple(values)


def _parse_axis(i, table, where_file, tree):
    where = f"{where_file}: axis {i}"
    if not isinstance(table, dict):
        raise UserError(f"{where}: each [[axis]] must be a table with key and values, or zip")
    unknown = sorted(set(table) - set(AXIS_KEYS))
    if unknown:
        raise UserError(f"{where}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}; "
                        f"an axis takes {', '.join(AXIS_KEYS)}")  # fmt: skip
    name = table.get("name")
    if name is not None and (not isinstance(name, str) or not name):
        raise UserError(f"{where}: name must be a non-empty string (got {name!r})")
    if "zip" in table:
        if "key" in table or "values" in table:
            raise UserError(f"{where}: give either key and values, or zip (a zipped group), not both")
        group = table["zip"]
        if not isinstance(group, dict) or not group:
            raise UserError(f"{where}: zip must be a table of key = [values], e.g. "
                            'zip = { "domain.cell_size" = [0.02, 0.01], "time.max_dt" = [0.004, 0.002] }')  # fmt: skip
        if name is None:
            raise UserError(f"{where}: a zipped group needs a name, e.g. name = \"resolution\"")
        entries = _flatten(group)
    else:
        if "key" not in table or "values" not in table:
            missing = " and ".join(k for k in ("key", "values") if k not in table)
            raise UserError(f"{where}: missing {missing}; e.g. key = \"domain.cell_size\", values = [0.02, 0.01]")
        if not isinstance(table["key"], str) or not table["key"]:
            raise UserError(f"{where}: key must be a case key path as a string, e.g. \"wave.0.height\"")
        entries = {table["key"]: table["values"]}
    keys, values = [], []
    for key, vals in entries.items():
        vals = _value_list(vals, f"{where} ({key})")
        if key == BACKEND_KEY:
            bad = [v for v in vals if v not in BACKENDS]
            if bad:
                raise UserError(f"{where}: backend {bad[0]!r} is not a backend; use {', '.join(BACKENDS)}")
        else:
            check_key_path(tree, key, where)
        keys.append(key)
        values.append(vals)
    sizes = {len(v) for v in values}
    if len(sizes) > 1:
        raise UserError(f"{where}: the zipped lists have different lengths ("
                        + ", ".join(f"{k}: {len(v)}" for k, v in zip(keys, values)) + "); they advance together")
    return Axis(name or keys[0], tuple(keys), tuple(values))


def load_sweep(path, overrides=()) -> SweepSpec:
    """Read, check and expand a sweep file.

    Args:
        path: the sweep file (TOML).
        overrides: ``KEY=VALUE`` texts (``gridwaves sweep --set``) added to the file's
            [set], replacing its values: a sweep scaled to another machine keeps its file.

    Returns:
        The ``SweepSpec``, with every member's case validated.

    Raises:
        UserError: the file is missing, not TOML, or has an unknown key, a key path the
            base case lacks, an empty or mixed axis, or a member whose case is invalid.
    """
    path = Path(path)
    if not path.is_file():
        from ..shipped import shipped_file, shipped_names

        path = shipped_file("cases/sweeps", str(path)) or path
        if not path.is_file():
            raise UserError(f"sweep file {path} not found; shipped sweeps, by name: "
                            f"{', '.join(shipped_names('cases/sweeps'))}")  # fmt: skip
    text = path.read_text()
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"sweep file {path} is not valid TOML: {exc}") from None
    where = f"sweep file {path}"
    unknown = sorted(set(raw) - set(TOP_KEYS))
    if unknown:
        hint = ""
        close = difflib.get_close_matches(unknown[0], TOP_KEYS, n=1)
        if close:
            hint = f" (did you mean '{close[0]}'?)"
        raise UserError(f"{where}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(unknown)}{hint}; "
                        f"a sweep file takes {', '.join(TOP_KEYS)}")  # fmt: skip
    if "case" not in raw:
        raise UserError(f"{where}: missing case, the base case file, e.g. case = \"../plunging_2d.toml\"")
    if not isinstance(raw["case"], str):
        raise UserError(f"{where}: case must be a path (a string), relative to the sweep file")
    case_path = (path.parent / raw["case"]).resolve()
    if not case_path.is_file():
        raise UserError(f"{where}: base case {raw['case']} not found (looked for {case_path}; "
                        "paths are relative to the sweep file)")  # fmt: skip
    try:
        base_raw = tomllib.loads(case_path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{where}: base case {case_path} is not valid TOML: {exc}") from None
    base_case = Case(validate_raw(base_raw, str(case_path)), case_path, base_raw)
    tree = base_case.spec.model_dump()

    name = raw.get("name", path.stem)
    if not isinstance(name, str) or not name or any(c in name for c in "/\\"):
        raise UserError(f"{where}: name must be a non-empty string without slashes (got {name!r})")
    description = raw.get("description", "")
    backend = raw.get("backend", "grid")
    if backend not in BACKENDS:
        raise UserError(f"{where}: backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    device = raw.get("device", "auto")
    if device not in DEVICES:
        raise UserError(f"{where}: device {device!r}: expected one of {', '.join(DEVICES)} "
                        "(each local worker gets its own GPU; a cluster's workers choose theirs)")  # fmt: skip
    timeout = raw.get("timeout")
    if timeout is not None and (isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or timeout <= 0):
        raise UserError(f"{where}: timeout must be a number of seconds > 0 (got {timeout!r})")
    per_gpu = raw.get("workers_per_gpu", 1)
    if isinstance(per_gpu, bool) or not isinstance(per_gpu, int) or per_gpu < 1:
        raise UserError(f"{where}: workers_per_gpu must be a whole number >= 1 (got {per_gpu!r})")

    fixed_table = raw.get("set", {})
    if not isinstance(fixed_table, dict):
        raise UserError(f"{where}: set must be a table of case key = value, e.g. [set] \"time.duration\" = 1.0")
    fixed = _flatten(fixed_table)
    for key in fixed:
        check_key_path(tree, key, f"{where}: [set]")
    from_command_line = set()
    for text in overrides:
        key_path, value = parse_override(text)
        key = ".".join(str(p) for p in key_path)
        check_key_path(tree, key, f"--set {text}")
        fixed[key] = value
        from_command_line.add(key)

    axis_tables = raw.get("axis", [])
    if not isinstance(axis_tables, list) or not axis_tables:
        raise UserError(f"{where}: no [[axis]]; add at least one, e.g.\n[[axis]]\nkey = \"domain.cell_size\"\n"
                        "values = [0.02, 0.01]")  # fmt: skip
    axes = [_parse_axis(i, t, where, tree) for i, t in enumerate(axis_tables)]
    if not any(BACKEND_KEY in a.keys for a in axes):
        axes.append(Axis(BACKEND_KEY, (BACKEND_KEY,), ((backend,),)))
    seen_keys, seen_names = {}, {}
    for i, a in enumerate(axes):
        for k in a.keys:
            if k in seen_keys:
                raise UserError(f"{where}: key '{k}' is in axes {seen_keys[k]} and {i}; a key belongs to one axis "
                                "(zip keys that change together)")  # fmt: skip
            if k in from_command_line:
                raise UserError(f"--set {k}: axis {i} of {path} sweeps this key; set only keys the sweep holds fixed")
            if k in fixed:
                raise UserError(f"{where}: key '{k}' is both in [set] and axis {i}; keep one")
            seen_keys[k] = i
            # a zipped key names a coordinate along its axis, so it must not be another axis's name
            if k != a.name and k in [b.name for b in axes]:
                raise UserError(f"{where}: key '{k}' of axis {i} is also the name of another axis")
    for i, a in enumerate(axes):
        if a.name in RESERVED_NAMES:
            raise UserError(f"{where}: axis {i}: the name {a.name!r} is taken by the summary; choose another name")
        if a.name in seen_names:
            raise UserError(f"{where}: axes {seen_names[a.name]} and {i} are both named {a.name!r}")
        seen_names[a.name] = i

    members = _expand(base_raw, case_path, fixed, axes, where)
    if not all("eta" in m.case.spec.output.fields for m in members):
        raise UserError(f"{where}: keep 'eta' in output.fields: the sweep tells a swell from a breaking wave by "
                        "its surface_crossings")  # fmt: skip
    return SweepSpec(path=path.resolve(), text=text, name=name, description=description, case_path=case_path,
                     device=device, timeout=float(timeout) if timeout is not None else None, workers_per_gpu=per_gpu,
                     fixed=tuple(fixed.items()), axes=tuple(axes), members=tuple(members))  # fmt: skip


def _expand(base_raw, case_path, fixed, axes, where):
    members = []
    for index in itertools.product(*(range(a.size) for a in axes)):
        parameters = {}
        for a, i in zip(axes, index):
            parameters.update(a.point(i))
        raw = copy.deepcopy(base_raw)
        for key, value in [*fixed.items(), *((k, v) for k, v in parameters.items() if k != BACKEND_KEY)]:
            apply_override(raw, _split(key), copy.deepcopy(value), f"{key}={value!r}")
        label = ", ".join(f"{k}={_show(v)}" for k, v in parameters.items())
        try:
            spec = validate_raw(raw, str(case_path))
        except UserError as exc:
            raise UserError(f"{where}: member {label}: {exc}") from None
        backend = parameters[BACKEND_KEY]
        members.append(Member(member_id(spec, backend), index, parameters, backend, Case(spec, case_path, raw)))
    return members


def member_id(spec, backend):
    """12 hex digits identifying one run: the backend and its resolved case, without the other backend's table."""
    data = spec.model_dump(mode="json")
    for other in BACKENDS:
        if other != backend:
            data.pop(other, None)
    blob = json.dumps({"backend": backend, "case": data}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]
