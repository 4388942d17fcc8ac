"""Shared fixtures: default and simplified parameter sets."""

import dataclasses

import pytest

from drake_tt.core.params import Params


@pytest.fixture
def params() -> Params:
    return Params()


@pytest.fixture
def vacuum() -> Params:
    """No drag and no Magnus force: flight is a parabola."""
    p = Params()
    return dataclasses.replace(
        p, ball=dataclasses.replace(p.ball, drag_coefficient=0.0, magnus_coefficient=0.0)
    )
