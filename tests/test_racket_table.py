"""The racket blade against the table top: the geometry (exact depth, the programs'
conservative clearance), both ball-program formulations on a cell whose hitting volume
lies over the table, a half-metre blade, and the independent checks of the ball plan and
of the arm's stroke."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from pydrake.trajectories import PiecewisePolynomial

from drake_tt.core.blade import blade_may_reach_table, blade_table_clearance, blade_table_depth
from drake_tt.core.params import Params, TableGeometry
from drake_tt.evaluation.scenarios import STANDARD, TOPSPIN
from drake_tt.planning.arm_program import ArmOptions, hit_tolerances
from drake_tt.planning.ball_program import (
    FAILED,
    BallRequest,
    PlannerOptions,
    RacketHit,
    plan_ball,
)
from drake_tt.planning.verification import check_plan, verify_ball_plan
from drake_tt.robot.arm_check import check_stroke
from drake_tt.robot.cell import load_cell
from drake_tt.robot.scene import ArmKinematics
from drake_tt.sim.incoming import predict_incoming

GEOMETRY = TableGeometry()
OVER_TABLE = Path(__file__).parent / "cells" / "over_table.yaml"
# A flat, fast ball that bounces near our end line and rises slowly: low over the table
# in the over-table cell's hitting volume.
LOW_BALL = np.array([1.2, 0.1, 0.2, -6.0, 0.0, 2.0, 0.0, 0.0, 0.0])


def lowest_height(center, normal, radius):
    """The analytic lowest point of a tilted disc: c_z - r sqrt(1 - n_z^2)."""
    return center[2] - radius * np.sqrt(1.0 - normal[2] ** 2)


def sampled_depth(center, normal, radius, geometry=GEOMETRY, rings=200, spokes=720):
    """The blade's depth in the table top from a dense polar grid of its disc."""
    helper = np.array([0.0, 0.0, 1.0]) if abs(normal[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    a = np.cross(normal, helper)
    a /= np.linalg.norm(a)
    b = np.cross(normal, a)
    rho, theta = np.meshgrid(np.linspace(0, radius, rings), np.linspace(0, 2 * np.pi, spokes))
    points = (
        center + (rho * np.cos(theta)).reshape(-1, 1) * a + (rho * np.sin(theta)).reshape(-1, 1) * b
    )
    over = (np.abs(points[:, 0]) <= geometry.half_length) & (
        np.abs(points[:, 1]) <= geometry.half_width
    )
    z = points[over, 2]
    if z.size == 0 or z.min() >= 0.0 or z.max() <= -geometry.thickness:
        return 0.0
    return -float(z.min())


# -- geometry ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "center, normal, radius, depth",
    [
        # Upright face over the table: its lowest point is r below its centre.
        ((-1.0, 0.0, 0.03), (1.0, 0.0, 0.0), 0.075, 0.045),
        # Tilted by 30 deg: c_z - r cos(30 deg).
        (
            (-1.0, 0.2, 0.03),
            (np.cos(0.5236), 0.0, np.sin(0.5236)),
            0.075,
            0.075 * np.cos(0.5236) - 0.03,
        ),
        # Entirely above the table plane.
        ((-1.0, 0.0, 0.08), (1.0, 0.0, 0.0), 0.075, 0.0),
        # Behind the end line (x = -1.37) with its upright disc in the plane x = -1.40.
        ((-1.40, 0.0, 0.0), (1.0, 0.0, 0.0), 0.075, 0.0),
        # In the plane y = 0, 3 cm behind the end line: the end line cuts a chord whose
        # lowest point is sqrt(r^2 - 0.03^2) below the centre.
        ((-1.40, 0.0, 0.0), (0.0, 1.0, 0.0), 0.075, np.sqrt(0.075**2 - 0.03**2)),
        # Entirely below the table top.
        ((-1.0, 0.0, -0.2), (1.0, 0.0, 0.0), 0.075, 0.0),
    ],
)
def test_the_blades_depth_in_the_table_top_is_exact(center, normal, radius, depth):
    normal = np.asarray(normal) / np.linalg.norm(normal)
    assert blade_table_depth(np.array(center), normal, radius, GEOMETRY) == pytest.approx(
        depth, abs=1e-12
    )


def random_blades(count, seed=0):
    """Blades near our end of the table and its side lines, of 5-50 cm radius."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        center = np.array(
            [rng.uniform(-1.6, -1.1), rng.uniform(-1.0, 1.0), rng.uniform(-0.05, 0.12)]
        )
        normal = rng.normal(size=3)
        yield center, normal / np.linalg.norm(normal), rng.uniform(0.05, 0.5)


def test_the_exact_depth_agrees_with_a_dense_sampling_of_the_disc():
    worst = 0.0
    for center, normal, radius in random_blades(60):
        exact = blade_table_depth(center, normal, radius, GEOMETRY)
        sampled = sampled_depth(center, normal, radius)
        assert sampled <= exact + 1e-12  # the samples are points of the disc
        worst = max(worst, exact - sampled)
    # The grid's resolution: rings r/200 apart, spokes 0.5 deg apart (at most ~1.5 mm).
    assert worst < 2e-3


def test_the_programs_clearance_is_conservative_and_exact_over_the_table():
    over = 0
    for center, normal, radius in random_blades(3000, seed=1):
        clearance = blade_table_clearance(center, normal, radius, GEOMETRY)
        depth = blade_table_depth(center, normal, radius, GEOMETRY)
        if clearance > 0.0:
            assert depth == 0.0, (center, normal, radius)
        footprint_over_table = (
            abs(center[0]) + radius * np.sqrt(1 - normal[0] ** 2) < GEOMETRY.half_length
            and abs(center[1]) + radius * np.sqrt(1 - normal[1] ** 2) < GEOMETRY.half_width
        )
        low = lowest_height(center, normal, radius)
        if footprint_over_table and low > -GEOMETRY.thickness:
            over += 1
            assert (clearance > 0.0) == (depth == 0.0), (center, normal, radius)
            if depth == 0.0:  # the lowest point's height, to the smoothing (r 1e-3)
                assert clearance == pytest.approx(low, abs=1e-3 * radius)
            else:
                assert depth == pytest.approx(-low, abs=1e-12)
    assert over > 50


def test_only_hitting_volumes_near_the_table_get_the_blade_constraint():
    radius = Params().racket.radius
    for cell, near in ((load_cell(), False), (load_cell(str(OVER_TABLE)), True)):
        w = cell.volume()
        lower, upper = (w.x[0], w.y[0], w.z[0]), (w.x[1], w.y[1], w.z[1])
        assert blade_may_reach_table(lower, upper, radius, GEOMETRY, 0.01) is near, cell.name
    # A half-metre blade reaches the table from the default cell's volume.
    w = load_cell().volume()
    lower, upper = (w.x[0], w.y[0], w.z[0]), (w.x[1], w.y[1], w.z[1])
    assert blade_may_reach_table(lower, upper, 0.5, GEOMETRY, 0.01)


# -- the ball program -------------------------------------------------------------------


@pytest.fixture(scope="module")
def over_table_options():
    return PlannerOptions.for_cell(load_cell(str(OVER_TABLE)))


def test_the_low_ball_passes_the_over_table_volume_where_a_blade_would_be_in_the_table(
    over_table_options,
):
    """The test's premise: the ball crosses the hitting volume over the table so low that
    an upright blade touching it would reach into the table top."""
    params = Params()
    incoming = predict_incoming(LOW_BALL, params)
    w = over_table_options.workspace
    inside = [p for p in incoming.after_state[:, 0:3] if w.contains(p - [params.ball.radius, 0, 0])]
    assert inside
    assert all(abs(p[0]) < GEOMETRY.half_length - params.racket.radius for p in inside)
    assert min(p[2] for p in inside) < params.racket.radius - 0.02


@pytest.mark.parametrize("formulation", ["shooting", "report"])
def test_plans_over_the_table_keep_the_blade_out_of_the_table_top(over_table_options, formulation):
    params = Params()
    options = dataclasses.replace(over_table_options, formulation=formulation)
    plan = plan_ball(BallRequest(LOW_BALL, np.array([0.9, -0.3]), 0.45), params, options=options)
    if plan.status == FAILED:  # an honest failure names the blade
        assert "blade_above_table" in plan.message, plan.message
        return
    hit = plan.hit
    assert blade_table_depth(hit.racket_position, hit.racket_normal, 0.075, GEOMETRY) == 0.0
    low = lowest_height(hit.racket_position, hit.racket_normal, params.racket.radius)
    assert low >= options.table_clearance - 1e-6, low
    assert check_plan(plan, params) == []
    verification = verify_ball_plan(plan, params)
    assert verification.legal, verification.reason


@pytest.mark.parametrize("formulation", ["shooting", "report"])
def test_an_impossible_clearance_fails_naming_the_blade(over_table_options, formulation):
    """20 cm between the blade and the table cannot be had in a volume at most 10 cm high
    over the table: an honest failure."""
    options = dataclasses.replace(over_table_options, formulation=formulation, table_clearance=0.2)
    plan = plan_ball(BallRequest(LOW_BALL, np.array([0.9, -0.3]), 0.45), Params(), options=options)
    assert plan.status == FAILED and "blade_above_table" in plan.message, plan.message


def test_both_checks_fail_a_ball_plan_with_the_blade_in_the_table(over_table_options):
    params = Params()
    plan = plan_ball(
        BallRequest(LOW_BALL, np.array([0.9, -0.3]), 0.45), params, options=over_table_options
    )
    assert plan.hit is not None, plan.message
    hit = plan.hit
    sunk = hit.racket_position - [0.0, 0.0, 0.04]  # 4 cm lower, still over the table
    depth = -lowest_height(sunk, hit.racket_normal, params.racket.radius)
    assert depth > 0.02
    plan.hit = dataclasses.replace(
        hit, racket_position=sunk, ball_position=hit.ball_position - [0.0, 0.0, 0.04]
    )
    expected = f"the blade reaches {depth * 1e3:.1f} mm into the table top"
    assert f"hit: {expected}" in check_plan(plan, params)
    verification = verify_ball_plan(plan, params)
    assert not verification.legal and verification.reason == f"{expected} at the hit"


def test_a_half_metre_blade_stays_out_of_the_table_top():
    base = Params()
    params = dataclasses.replace(base, racket=dataclasses.replace(base.racket, radius=0.5))
    for scenario in (TOPSPIN, *STANDARD[:3]):
        for formulation in ("shooting", "report"):
            plan = plan_ball(
                scenario.request(), params, options=PlannerOptions(formulation=formulation)
            )
            if plan.status == FAILED:
                assert "blade_above_table" in plan.message, plan.message
                continue
            hit = plan.hit
            assert blade_table_depth(hit.racket_position, hit.racket_normal, 0.5, GEOMETRY) == 0
            assert check_plan(plan, params) == [], (scenario.name, formulation)


# -- the arm's stroke -------------------------------------------------------------------


@pytest.fixture(scope="module")
def over_table_arm():
    return ArmKinematics(load_cell(str(OVER_TABLE)))


def _hit_at(kinematics, trajectory, t):
    q = trajectory.value(t)[:, 0]
    v = trajectory.MakeDerivative(1).value(t)[:, 0]
    X = kinematics.racket_pose(q)
    velocity, _ = kinematics.racket_velocity(q, v)
    zero = np.zeros(3)
    n = X.rotation().col(2)
    return RacketHit(t, X.translation(), zero, zero, zero, zero, X.translation(), n, velocity,
                     0.0, 0.0)  # fmt: skip


def _lowered(kinematics, height):
    """Home with the shoulder (joint 2) turned until the face centre is ``height`` above
    the table (bisection on forward kinematics)."""
    lo, hi = 0.0, 0.8
    for _ in range(60):
        q = kinematics.home.copy()
        q[1] += 0.5 * (lo + hi)
        z = kinematics.racket_pose(q).translation()[2]
        lo, hi = ((0.5 * (lo + hi)), hi) if z > height else (lo, 0.5 * (lo + hi))
    return q


@pytest.mark.parametrize("height", [0.03, 0.12])
def test_the_arm_check_finds_the_blade_in_the_table_along_the_stroke(over_table_arm, height):
    """Home over the table, down to a face centre at ``height``, and back: the blade's
    depth from forward kinematics is c_z - r sqrt(1 - n_z^2) below the top at the bottom."""
    kinematics, radius = over_table_arm, Params().racket.radius
    q_low = _lowered(kinematics, height)
    X = kinematics.racket_pose(q_low)
    n = X.rotation().col(2)
    # The whole blade over the table (the footprint's half extent along x: r sqrt(1 - n_x^2)).
    assert abs(X.translation()[0]) + radius * np.sqrt(1 - n[0] ** 2) < GEOMETRY.half_length
    depth = max(0.0, -lowest_height(X.translation(), n, radius))
    t = np.array([0.0, 0.5, 1.0])
    q = np.column_stack([kinematics.home, q_low, kinematics.home])
    trajectory = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(
        t, q, np.zeros(kinematics.num_joints), np.zeros(kinematics.num_joints)
    )
    hit = _hit_at(kinematics, trajectory, 0.5)
    check = check_stroke(trajectory, hit, kinematics, hit_tolerances(ArmOptions()))
    blade = [p for p in check.problems if "table top" in p]
    if depth > 0.0:
        assert depth > 0.02
        assert not check.clear_of_table and not check.ok
        assert blade == [
            f"the blade goes {depth * 1e3:.1f} mm into the table top (deepest at t = 0.500 s)"
        ]
    else:
        assert check.clear_of_table and not blade, check.problems
