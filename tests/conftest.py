"""Shared fixtures: default and simplified parameter sets."""

import dataclasses
import json
from pathlib import Path

import pytest

from drake_tt.core.params import AeroModel, Params


@pytest.fixture
def params() -> Params:
    return Params()


def with_aero(params: Params, model: str) -> Params:
    """``params`` with the flight's lift model set explicitly: the seed report's constant
    model (k_D = 0.1414, k_M = 0.001: the preset ``seed_report``'s flight), or a strongly
    saturating ``spin_ratio`` lift (S_h = 0.3, low-spin slope k_M = 0.004) whose saturation
    terms dominate at the test states' S ~ 0.3-1."""
    if model == "constant":
        ball = dataclasses.replace(
            params.ball,
            aero_model=AeroModel.CONSTANT,
            drag_coefficient=0.1414,
            magnus_coefficient=0.001,
        )
    else:
        ball = dataclasses.replace(
            params.ball,
            aero_model=AeroModel.SPIN_RATIO,
            lift_half_spin=0.3,
            magnus_coefficient=0.004,
        )
    return dataclasses.replace(params, ball=ball)


@pytest.fixture(params=["constant", "spin_ratio"])
def aero_params(request) -> Params:
    """The default parameters under each lift model (:func:`with_aero`)."""
    return with_aero(Params(), request.param)


@pytest.fixture
def vacuum() -> Params:
    """No drag and no Magnus force: flight is a parabola."""
    p = Params()
    return dataclasses.replace(
        p, ball=dataclasses.replace(p.ball, drag_coefficient=0.0, magnus_coefficient=0.0)
    )


# -- every JSON document the CLI writes in a test is validated against its schema ------

SCHEMAS = Path(__file__).resolve().parent.parent / "docs" / "schema"
VALIDATED = {"simulate": 0, "plan": 0, "play": 0, "rally": 0}


def schema_validator(kind: str):
    from jsonschema import Draft202012Validator

    schema = json.loads((SCHEMAS / f"{kind}.schema.json").read_text())
    Draft202012Validator.check_schema(schema)
    return Draft202012Validator(schema)


_VALIDATORS = {}


def validate_document(document: dict) -> str:
    """Validates a CLI document against its schema (simulate, plan, play or rally);
    returns the kind."""
    if "robots" in document and "shots" in document:
        kind = "rally"
    elif "replans" in document:
        kind = "play"
    else:
        kind = "simulate" if "trajectory" in document else "plan"
    if kind not in _VALIDATORS:
        _VALIDATORS[kind] = schema_validator(kind)
    # The document as a reader gets it: through the JSON text.
    from drake_tt.output.serialize import dumps

    _VALIDATORS[kind].validate(json.loads(dumps(document)))
    VALIDATED[kind] += 1
    return kind


@pytest.fixture(autouse=True)
def _validate_cli_json(monkeypatch):
    from drake_tt.app import common as cli

    original = cli.write_json

    def checked(destination, payload):
        validate_document(payload)
        return original(destination, payload)

    monkeypatch.setattr(cli, "write_json", checked)
