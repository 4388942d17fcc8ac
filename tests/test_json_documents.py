"""Every JSON document drake_tt writes is built from real result objects (one standard ball
plan and its re-simulation, and results assembled from them) and held against its schema in
docs/schema/ both ways: the document validates, every property the schema names is
produced, and every field of a result type is either carried at a property of the schema
or listed as omitted in ``serialize.FIELDS`` (so a field added to a result type, a property
renamed in serialize or a property dropped from a schema fails here)."""

import dataclasses
import json
import math
from importlib.metadata import version
from pathlib import Path

import numpy as np
import pytest
from jsonschema import Draft202012Validator

from drake_tt.control.closed_loop import ClosedLoopResult
from drake_tt.control.match import RallyResult, ShotRecord, TargetStrategy
from drake_tt.control.player import PlayerConfig, PlayResult, Replan
from drake_tt.control.rally import RallyPlan
from drake_tt.core.params import Params, params_to_dict
from drake_tt.evaluation.evaluate import EvaluateConfig, run_settings, settings_hash
from drake_tt.evaluation.real_shots import resolve_data
from drake_tt.evaluation.scenarios import TOPSPIN
from drake_tt.output import serialize
from drake_tt.perception.camera import CameraConfig
from drake_tt.planning.arm_program import ArmPlan, ArmStatus
from drake_tt.planning.ball_program import BallRequest, PlannerOptions, plan_ball
from drake_tt.planning.robust import measured_reality
from drake_tt.planning.robust_types import RobustOptions
from drake_tt.planning.verification import verify_ball_plan
from drake_tt.robot.cell import load_cell
from drake_tt.sim.racket import RacketState
from drake_tt.sim.rules import NEAR, call_rally

SCHEMAS = Path(__file__).resolve().parent.parent / "docs" / "schema"
VERSIONS = {
    "simulate": serialize.SIMULATE_SCHEMA_VERSION,
    "plan": serialize.PLAN_SCHEMA_VERSION,
    "play": serialize.PLAY_SCHEMA_VERSION,
    "evaluate_settings": serialize.EVALUATE_SETTINGS_SCHEMA_VERSION,
    "evaluate_row": serialize.EVALUATE_ROW_SCHEMA_VERSION,
    "evaluate_summary": serialize.EVALUATE_SUMMARY_SCHEMA_VERSION,
    "demo": serialize.DEMO_SCHEMA_VERSION,
    "rally": serialize.RALLY_SCHEMA_VERSION,
    "rally_row": serialize.RALLY_ROW_SCHEMA_VERSION,
    "rally_summary": serialize.RALLY_SUMMARY_SCHEMA_VERSION,
}


def schema(kind: str) -> dict:
    return json.loads((SCHEMAS / f"{kind}.schema.json").read_text())


def as_read(document: dict) -> dict:
    """The document as a reader gets it: through its JSON text."""
    return json.loads(serialize.dumps(document))


# -- the documents, from real results ---------------------------------------------------


def _arm(joints: int = 6) -> ArmPlan:
    """An arm plan as the arm program returns one (its samples, limits and hit errors)."""
    time = np.linspace(0.0, 0.4, 41)
    q = np.outer(np.sin(time), np.linspace(0.1, 0.6, joints))
    return ArmPlan(
        status=ArmStatus.SOLVED,
        message="the stroke meets the hit",
        hit_time=0.3,
        joint_names=[f"joint_a{i + 1}" for i in range(joints)],
        time=time,
        q=q,
        qdot=np.gradient(q, time, axis=0),
        within_limits=True,
        peak_joint_speed_fraction=0.5,
        peak_acceleration_fraction=0.4,
        peak_torque_fraction=0.3,
        hit_errors={"position_m": 1e-4, "normal_rad": 1e-3, "velocity_m_s": 1e-3},
        solve_time_s=0.25,
    )


@pytest.fixture(scope="module")
def results():
    params = Params()
    options = PlannerOptions.for_cell(load_cell("kr6"))
    plan = plan_ball(TOPSPIN.request(), params, options=options)
    assert plan.hit is not None, plan.message
    robust = plan_ball(
        TOPSPIN.request(), params, options=dataclasses.replace(options, robust=RobustOptions())
    )
    assert robust.robust is not None, robust.message
    auto = plan_ball(BallRequest(TOPSPIN.request().initial_state, None, None), params)
    assert auto.target_choice is not None and auto.target_choice.safe
    verification = verify_ball_plan(plan, params)
    run = verification.run
    tables = run.events_of("table")
    assert verification.hit is not None and tables, "the standard return hits and lands"
    landing = tables[-1]
    arm = _arm()
    hit = verification.hit
    loop = ClosedLoopResult(
        legal=verification.legal,
        reason=verification.reason,
        hit=hit,
        landing=landing,
        landing_time_after_hit=landing.time - hit.time,
        landing_error_m=verification.error_m,
        racket_at_hit=RacketState(
            position=plan.hit.racket_position,
            rotation=np.eye(3),
            velocity=plan.hit.racket_velocity,
            angular_velocity=np.zeros(3),
        ),
        racket_position_error_m=1e-3,
        racket_velocity_error_m_s=1e-2,
        ball=run,
        arm_time=arm.time,
        arm_q=arm.q,
        arm_torque_peak_fraction=0.3,
        wall_time_s=0.5,
    )
    rally = RallyPlan(ball=plan, arm=arm, closed_loop=loop, message=verification.reason,
                      timings={"closed_loop": 0.5}, retries=1)  # fmt: skip
    mean = np.asarray(TOPSPIN.request().initial_state, dtype=float)
    play = PlayResult(
        ok=True,
        message="the return landed legally",
        camera=CameraConfig(),
        config=PlayerConfig(),
        target=np.asarray(TOPSPIN.target, dtype=float),
        true_state=mean,
        hit=hit,
        landing=landing,
        legal=True,
        landing_error_m=0.01,
        spin_true=mean[6:9],
        spin_at_hit=mean[6:9] * 1.1,
        spin_error_at_hit=math.nan,  # written as null (and named by an evaluate line)
        position_rmse_m=2e-3,
        history=[(0.01 * i, mean, np.full(9, 0.01)) for i in range(3)],
        detections=[(0.01 * i, mean[0:3], mean[0:3]) for i in range(3)],
        replans=[
            Replan(
                0.05,
                0.02,
                "solved",
                plan.hit.time,
                plan.landing_position[0:2],
                hit_point=plan.hit.ball_position,
                probability_legal=robust.robust.probability_legal,
            )
        ],
        ball_plan=robust,
        target_choice=auto.target_choice,
        robust_options=RobustOptions(),
        reality=measured_reality(params).with_seed(7),
        planned_hit=plan.hit,
        arm_plan=arm,
        ball=run,
        arm_time=arm.time,
        arm_q=arm.q,
        wall_time_s=3.0,
    )
    # A two-robot rally's result around the same run: its racket event is the near robot's.
    events = [dataclasses.replace(e, racket=NEAR) if e.kind == "racket" else e for e in run.events]
    call = call_rally(events, params.geometry, serve=False)
    assert len(call.shots) == 1 and call.shots[0].legal, call
    shot = call.shots[0]
    match = RallyResult(
        call=call,
        shots=[
            ShotRecord(
                index=0, hitter=NEAR, robot="a", hit=shot.hit, landing=shot.landing, legal=True,
                racket_position=plan.hit.racket_position, racket_normal=plan.hit.racket_normal,
                racket_velocity=plan.hit.racket_velocity, target=np.asarray(TOPSPIN.target),
                planned_landing=plan.landing_position[0:2], landing_error_m=0.02,
                edge_margin_m=0.3, net_clearance_m=0.1,
                probability_legal=robust.robust.probability_legal, replans=play.replans,
                track_started=0.03,
            )
        ],
        serve_state=mean, serve=False, serve_id=None, ball=dataclasses.replace(run, events=events),
        arm_time=[arm.time, arm.time], arm_q=[arm.q, arm.q], robot_names=("a", "b"),
        cameras=(CameraConfig(), CameraConfig(seed=1)), config=PlayerConfig(),
        reality=measured_reality(params).with_seed(7), scenario="rally_kr6_rail.yaml",
        max_shots=50, wall_time_s=4.0, simulated_s=1.5,
        strategy=TargetStrategy.CENTER, robust_options=RobustOptions(),
    )  # fmt: skip
    return {
        "plan": plan, "robust": robust, "auto": auto, "verification": verification, "rally": rally,
        "play": play, "match": match,
    }  # fmt: skip


@pytest.fixture(scope="module")
def documents(results, tmp_path_factory) -> dict[str, list[dict]]:
    plan, verification, rally, play = (results[k] for k in ("plan", "verification", "rally",
                                                             "play"))  # fmt: skip
    unplanned = dataclasses.replace(plan, hit=None, knots=None, out_of_reach=True)
    config = EvaluateConfig(data="rallies", out=str(tmp_path_factory.mktemp("evaluate")))
    settings = run_settings(config, resolve_data(config.data), load_cell("kr6"), Params())
    digest = settings_hash(settings)
    row_settings = {"settings_hash": digest[:16], "cell": config.cell,
                    "target": settings["target"], "flight_time_s": settings["flight_time_s"],
                    "noise_m": settings["noise_m"]}  # fmt: skip
    incoming = TOPSPIN.request().initial_state
    outcomes = [
        serialize.shot_rally_json(rally, config.target, 1.0),
        serialize.shot_played_json(plan, play, 2.0),
        serialize.shot_played_json(unplanned, None, 0.1),
        serialize.shot_error_json("RuntimeError: the worker died"),
    ]
    rows = [
        json.loads(serialize.dump_row(serialize.evaluate_row_json(
            i, incoming, None if outcome["status"] == "error" else "host:1", row_settings,
            outcome)))
        for i, outcome in enumerate(outcomes)
    ]  # fmt: skip
    summary = serialize.evaluate_summary_json(
        rows, data=settings["data"], cell=config.cell, target=config.target,
        flight_time_s=config.flight_time, noise_m=config.noise_m, wall_s=3.0, played=4,
        settings_hash=digest, errors_now=1, interrupted=False,
        skipped_records={"non-finite value": 2}, bad_result_lines=0, plot="summary.png",
        parameters=params_to_dict(Params()),
    )  # fmt: skip
    rally_rows = [
        as_read(serialize.rally_row_json(0, 12, "0" * 16, "host:1", result=results["match"])),
        as_read(serialize.rally_row_json(1, 40, "0" * 16, None, error="RuntimeError: died")),
    ]
    demo_row = serialize.spin_return_json(TOPSPIN.name, TOPSPIN.spin, TOPSPIN.target, rally)
    demo_row["replay"] = "topspin.html"  # as the demo adds it with replays
    return {
        "simulate": [serialize.ball_run_json(verification.run)],
        "plan": [
            serialize.ball_plan_json(plan, verification),
            serialize.rally_json(rally),
            serialize.ball_plan_json(results["robust"], None),
            serialize.ball_plan_json(results["auto"], None),
        ],
        "play": [serialize.play_json(play)],
        "evaluate_settings": [serialize.evaluate_settings_json(settings, digest)],
        "evaluate_row": rows,
        "evaluate_summary": [summary],
        "demo": [serialize.demo_json([demo_row], "spin_experiment.png", True, "out")],
        "rally": [serialize.match_json(results["match"])],
        "rally_row": rally_rows,
        "rally_summary": [
            serialize.rally_summary_json(
                rally_rows,
                settings={"seed": 2025},
                settings_hash="0" * 64,
                played=2,
                wall_s=4.0,
                interrupted=False,
                bad_lines=0,
                plot="rally_summary.png",
                parameters=params_to_dict(Params()),
                serves={"tried": 3, "legal": 2, "not_legal": {"net": 1}},
            )
        ],
    }


# -- schema and document paths ----------------------------------------------------------


def _resolve(node: dict, root: dict) -> dict:
    while "$ref" in node:
        name = node["$ref"].removeprefix("#/$defs/")
        node = {**root["$defs"][name], **{k: v for k, v in node.items() if k != "$ref"}}
    return node


def schema_paths(node: dict, root: dict, prefix: str = "") -> set[str]:
    """Every property the schema names, as dotted paths (``[]``: an array's items)."""
    node = _resolve(node, root)
    found = set()
    for alternative in node.get("oneOf", []) + node.get("anyOf", []):
        found |= schema_paths(alternative, root, prefix)
    for name, child in node.get("properties", {}).items():
        path = f"{prefix}.{name}" if prefix else name
        found |= {path} | schema_paths(child, root, path)
    if isinstance(node.get("items"), dict):
        found |= schema_paths(node["items"], root, f"{prefix}[]")
    return found


def document_paths(value, prefix: str = "") -> set[str]:
    found = set()
    if isinstance(value, dict):
        for name, child in value.items():
            path = f"{prefix}.{name}" if prefix else name
            found |= {path} | document_paths(child, path)
    elif isinstance(value, list):
        for item in value:
            found |= document_paths(item, f"{prefix}[]")
    return found


# -- the tests --------------------------------------------------------------------------


@pytest.mark.parametrize("kind", sorted(VERSIONS))
def test_each_document_validates_and_carries_its_versions(documents, kind):
    validator = Draft202012Validator(schema(kind))
    Draft202012Validator.check_schema(validator.schema)
    assert validator.schema["properties"]["schema_version"] == {
        "const": VERSIONS[kind], "description": validator.schema["properties"][
            "schema_version"]["description"]}  # fmt: skip
    software = {name: version(name) for name in ("drake", "numpy", "numba")}
    for document in documents[kind]:
        document = as_read(document)
        validator.validate(document)
        assert list(document)[:2] == ["schema_version", "software"]
        assert document["schema_version"] == VERSIONS[kind]
        assert {k: document["software"][k] for k in software} == software
        assert document["software"]["drake_tt"] == serialize.software_versions()["drake_tt"]


@pytest.mark.parametrize("kind", sorted(VERSIONS))
def test_every_schema_property_is_produced(documents, kind):
    """The reverse of validation: a property the schema names that no document carries
    (renamed or dropped in serialize, or described but never written) fails."""
    root = schema(kind)
    produced = set().union(*(document_paths(as_read(d)) for d in documents[kind]))
    missing = sorted(schema_paths(root, root) - produced)
    assert not missing, f"{kind}.schema.json names properties no document carries: {missing}"


@pytest.mark.parametrize("entry", serialize.FIELDS, ids=lambda e: f"{e.kind}-{e.type.__name__}")
def test_every_field_of_a_result_type_is_carried_or_omitted(documents, entry):
    fields = {f.name for f in dataclasses.fields(entry.type)}
    declared = set(entry.carried) | set(entry.omitted)
    assert not set(entry.carried) & set(entry.omitted)
    assert fields == declared, (
        f"{entry.type.__name__}: fields {sorted(fields - declared)} are in neither "
        f"serialize.FIELDS' carried nor omitted (for {entry.kind}); fields "
        f"{sorted(declared - fields)} are not fields of the type"
    )
    root = schema(entry.kind)
    named = schema_paths(root, root)
    produced = set().union(*(document_paths(as_read(d)) for d in documents[entry.kind]))
    for field, paths in entry.carried.items():
        for path in paths:
            assert path in named, (
                f"{entry.type.__name__}.{field}: {entry.kind} schema has no {path}"
            )
            assert path in produced, f"{entry.type.__name__}.{field}: no document carries {path}"


def test_documented_values_are_the_results(results, documents):
    """Spot checks that the carried paths hold the fields' values, not just the names."""
    plan, verification = results["plan"], results["verification"]
    document = as_read(documents["plan"][0])
    for name in ("time", "ball_position", "racket_normal", "racket_velocity"):
        np.testing.assert_allclose(document["hit"][name], getattr(plan.hit, name))
    assert document["hit"]["racket_elevation_deg"] == pytest.approx(
        math.degrees(plan.hit.elevation))  # fmt: skip
    np.testing.assert_allclose(document["landing"]["simulated_position"],
                               verification.landing_position)  # fmt: skip
    assert document["solve_time_s"] == {"ball": plan.solve_time_s,
                                        "verify": verification.wall_time_s}  # fmt: skip
    run = as_read(documents["simulate"][0])
    np.testing.assert_allclose(run["trajectory"]["spin"], verification.run.spin)
    assert [e["kind"] for e in run["events"]] == [e.kind.value for e in verification.run.events]
    play = as_read(documents["play"][0])
    np.testing.assert_allclose(play["replans"][0]["hit_point"], plan.hit.ball_position)
    row = documents["evaluate_row"][1]
    assert row["non_finite"] == ["spin_error_at_hit"] and row["spin_error_at_hit"] is None


def test_software_versions_are_the_installed_ones():
    found = serialize.software_versions()
    assert list(found) == ["drake_tt", "drake", "numpy", "numba"]
    assert found["drake"] == version("drake") and found["numpy"] == np.__version__
    found["drake"] = "changed"  # a copy: the caller cannot change what others record
    assert serialize.software_versions()["drake"] == version("drake")


def test_the_robust_report_is_the_plans(results, documents):
    robust = results["robust"].robust
    document = as_read(documents["plan"][2])
    assert document["robust"] == as_read({"r": robust.to_dict()})["r"]
    assert document["robust"]["probability_legal"] == robust.probability_legal
    assert as_read(documents["plan"][0])["robust"] is None  # a nominal plan
    auto = as_read(documents["plan"][3])["target_choice"]
    choice = results["auto"].target_choice
    assert auto["target"] == list(choice.target) and auto["safe"] is True
    assert auto["candidates"] == len(choice.candidates) == 45
    play = as_read(documents["play"][0])
    assert play["robust"]["net_clearance_m"] == robust.net_clearance_m
    assert play["replans"][0]["probability_legal"] == robust.probability_legal
    assert play["robust_options"] == {"confidence": 0.995, "method": "linearised",
                                      "request_covariance": True}  # fmt: skip
    assert play["reality"]["seed"] == 7 and play["reality"]["racket_residuals"] == 415
