"""The JSON schemas in docs/schema are valid and describe what the CLI writes (every CLI
call in the tests is validated by the autouse fixture in conftest.py; here the cases that
no other test writes)."""

import json

from conftest import VALIDATED, schema_validator, validate_document

from drake_tt.app.cli import main

BALL = ["--position", "1.2,0.1,0.3", "--velocity", "-4.5,0,1.5", "--spin", "0,-60,0"]


def test_schemas_are_valid_json_schemas():
    for kind in ("simulate", "plan"):
        schema_validator(kind)


def test_contact_run_and_failed_plan_validate(tmp_path):
    out = tmp_path / "a.json"
    assert main(["simulate", "--position", "0.5,0,0.3", "--velocity", "0,0,0", "--duration",
                 "5", "--json", str(out)]) == 0  # fmt: skip
    data = json.loads(out.read_text())
    assert data["end"] == "rest" and validate_document(data) == "simulate"
    # A ball that misses our half: a failed plan, no hit.
    assert main(["plan", "--no-arm", "--position", "1.2,0.1,0.3", "--velocity", "-9.5,0,1.5",
                 "--target", "0.9,0", "--time", "0.45", "--json", str(out)]) == 1  # fmt: skip
    data = json.loads(out.read_text())
    assert data["status"] == "failed" and data["hit"] is None
    assert validate_document(data) == "plan"


def test_a_document_that_breaks_the_schema_is_caught():
    import pytest
    from jsonschema import ValidationError

    with pytest.raises(ValidationError):
        validate_document({"end": "teleported", "events": [], "trajectory": {}})
    assert VALIDATED["simulate"] > 0
