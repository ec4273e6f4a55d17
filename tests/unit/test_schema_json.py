"""``gridwaves schema --json``: a JSON Schema that every shipped case passes and that catches
the mistakes an editor should underline (unknown keys, wrong types, values out of range)."""

import json
import tomllib

import jsonschema
import pytest

from gridwaves.cli import main
from gridwaves.shipped import shipped_file, shipped_names


@pytest.fixture(scope="module")
def schema():
    from gridwaves.case import schema_json

    return schema_json()


def test_cli_prints_the_schema(capsys):
    assert main(["schema", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)
    jsonschema.Draft202012Validator.check_schema(printed)
    assert set(printed["required"]) >= {"domain", "water", "time"}


def test_every_shipped_case_is_valid(schema):
    names = shipped_names("cases")
    assert "plunging_2d" in names and len(names) >= 10
    for name in names:
        jsonschema.validate(tomllib.loads(shipped_file("cases", name).read_text()), schema)


@pytest.mark.parametrize("change, where", [
    (lambda c: c["domain"].update(cell_sise=0.02), "cell_sise"),  # a typo of a key
    (lambda c: c["domain"].update(cell_size="fine"), "fine"),  # a string for a number
    (lambda c: c["water"].update(level=-0.1), "-0.1"),  # below its minimum
    (lambda c: c["output"].update(fields=["eta", "vorticity"]), "vorticity"),  # not a field name
    (lambda c: c["grid"].update(transfer="pic"), "pic"),  # not one of the choices
])  # fmt: skip
def test_mistakes_are_rejected(schema, change, where):
    case = tomllib.loads(shipped_file("cases", "plunging_2d").read_text())
    case.setdefault("output", {}).setdefault("fields", ["eta"])
    case.setdefault("grid", {})
    change(case)
    with pytest.raises(jsonschema.ValidationError, match=where):
        jsonschema.validate(case, schema)


def test_several_output_tables_are_in_the_schema(schema):
    case = tomllib.loads(shipped_file("cases", "plunging_2d").read_text())
    case["output"] = [case["output"], {"name": "mid", "fields": ["velocity"], "slice": {"z": 0.1}, "average": True}]
    jsonschema.validate(case, schema)
    case["output"][1]["slice"] = {"w": 0.1}
    with pytest.raises(jsonschema.ValidationError, match="'w'"):
        jsonschema.validate(case, schema)
