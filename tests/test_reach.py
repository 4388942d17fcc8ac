"""The reachability map: shipped for the models it was built from, its gradient exact, its
answers held to the arm program's own inverse kinematics, placed on the rail's carriage,
and respected by the ball program."""

import math
from pathlib import Path

import numpy as np
import pytest

from drake_tt.core.params import Params
from drake_tt.planning.arm_program import hit_configuration
from drake_tt.planning.ball_program import PlannerOptions, plan_ball
from drake_tt.planning.ball_types import RacketHit, face_normal
from drake_tt.robot.cell import load_cell
from drake_tt.robot.reach import REACHED_M, ReachMap, cell_reach, models_sha256
from drake_tt.robot.reach_build import GridSpec, build_reach_map
from drake_tt.robot.scene import ArmKinematics

ROOT = Path(__file__).resolve().parent.parent

FIXED, RAIL = load_cell("kr6"), load_cell("kr6_rail")


def _hit(p, elevation, azimuth) -> RacketHit:
    n = face_normal(elevation, azimuth)
    zero = np.zeros(3)
    return RacketHit(0.0, p, zero, zero, zero, zero, np.asarray(p), n, zero, elevation, azimuth)


def test_the_shipped_map_is_built_from_the_shipped_models():
    reach_map = ReachMap.load(FIXED.model_path(FIXED.reach_map))
    assert reach_map.models_sha256 == models_sha256(FIXED)
    # Reached nodes have margins >= 0; the others a negative one, no further out than
    # their IK distance.
    inside = reach_map.residual == 0.0
    assert 0.2 < inside.mean() < 0.95
    assert np.all(reach_map.margin[inside] >= 0.0)
    outside = reach_map.margin[~inside]
    assert np.all(outside < 0.0)
    assert np.all(-outside <= np.minimum(reach_map.residual[~inside], 0.5) + 1e-6)


@pytest.mark.parametrize("cell", [FIXED, RAIL], ids=["kr6", "kr6_rail"])
def test_margin_gradient_matches_finite_differences(cell):
    reach = cell_reach(cell)
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(40):
        x = np.array([rng.uniform(-1.85, -1.45), rng.uniform(-0.5, 0.5), rng.uniform(0.1, 0.4)])
        e, a = rng.uniform(-0.6, 0.8), rng.uniform(-0.8, 0.8)
        value, grad, s = reach.margin(x, e, a)
        numeric = np.zeros(5)
        for k in range(5):
            d = np.zeros(5)
            d[k] = 1e-6
            plus = reach.margin(x + d[0:3], e + d[3], a + d[4])
            minus = reach.margin(x - d[0:3], e - d[3], a - d[4])
            if plus[2] != s or minus[2] != s:
                break  # the best carriage position switched: not differentiable here
            numeric[k] = (plus[0] - minus[0]) / 2e-6
        else:
            np.testing.assert_allclose(grad, numeric, atol=1e-5)
            checked += 1
    assert checked >= 30


def test_the_map_agrees_with_the_arm_programs_inverse_kinematics():
    """Random hits in the hitting volume (the face normals a return uses), classified by
    the map where it is sure (|margin| > 3 cm) and by the arm program's IK."""
    reach, kinematics = cell_reach(FIXED), ArmKinematics(FIXED)
    rng = np.random.default_rng(11)
    agree = total = 0
    disagreements = []
    while total < 60:
        p = np.array([rng.uniform(-1.95, -1.35), rng.uniform(-0.75, 0.75), rng.uniform(0.0, 0.5)])
        e, a = math.radians(rng.uniform(-30, 60)), math.radians(rng.uniform(-60, 60))
        margin = reach.margin(p, e, a)[0]
        if abs(margin) < 0.03:
            continue
        total += 1
        reached = hit_configuration(kinematics, _hit(p, e, a)) is not None
        if reached == (margin > 0):
            agree += 1
        else:
            disagreements.append((p.round(3).tolist(), round(margin, 3), reached))
    assert agree / total >= 0.95, disagreements


# Hits the ball program may propose: at least its reach margin inside the map.
SAFE_MARGIN_M = PlannerOptions().reach_margin


@pytest.mark.parametrize(
    "cell, half_width, count, seed",
    [(FIXED, 0.75, 1000, 1), (RAIL, 1.7, 400, 5)],
    ids=["kr6", "kr6_rail"],
)
def test_every_hit_the_map_calls_safe_is_reached_by_the_arm_program(cell, half_width, count, seed):
    """The unsafe direction — the map says reachable with the planner's margin, the arm
    program's IK finds no configuration — never happens on random hits in and around the
    hitting volume (the normals a return uses)."""
    assert SAFE_MARGIN_M >= 0.02
    reach, kinematics = cell_reach(cell), ArmKinematics(cell)
    rng = np.random.default_rng(seed)
    safe, unsafe = 0, []
    for _ in range(count):
        p = np.array(
            [rng.uniform(-1.95, -1.35), rng.uniform(-half_width, half_width), rng.uniform(0, 0.5)]
        )
        e, a = math.radians(rng.uniform(-30, 60)), math.radians(rng.uniform(-60, 60))
        margin = reach.margin(p, e, a)[0]
        if margin < SAFE_MARGIN_M:
            continue
        safe += 1
        if hit_configuration(kinematics, _hit(p, e, a)) is None:
            unsafe.append((p.round(3).tolist(), round(math.degrees(e), 1),
                           round(math.degrees(a), 1), round(margin, 3)))  # fmt: skip
    assert safe > 0.8 * count  # most of these hits are inside, so the check has teeth
    assert unsafe == [], f"{len(unsafe)} of {safe} safe hits not reached: {unsafe}"


def test_a_rail_margin_is_the_fixed_arms_at_the_best_carriage_position():
    fixed, rail = cell_reach(FIXED), cell_reach(RAIL)
    assert fixed.samples == 1 and rail.samples == 11 and rail.travel == (-1.0, 1.0)
    np.testing.assert_allclose(rail.axis, [0.0, 1.0, 0.0], atol=1e-12)
    for y in (-1.2, -0.6, 0.0, 0.9, 1.3):
        p = np.array([-1.6, y, 0.25])
        value, _, s = rail.margin(p, 0.1, -0.2)
        assert value == pytest.approx(fixed.margin(p - [0.0, s, 0.0], 0.1, -0.2)[0])
        # The search (11 positions, then halving around the best) finds the best of 201
        # positions every centimetre to within 5 mm of margin.
        dense = [fixed.margin(p - [0.0, t, 0.0], 0.1, -0.2)[0] for t in np.linspace(-1, 1, 201)]
        assert max(dense) - 0.005 <= value <= max(dense) + 1e-9
    # A wide ball beyond the fixed arm's reach is well inside the rail cell's.
    wide = np.array([-1.6, 1.1, 0.25])
    assert fixed.margin(wide, 0.1, -0.2)[0] < -0.1 < 0.1 < rail.margin(wide, 0.1, -0.2)[0]


def test_the_ball_program_keeps_its_hit_inside_the_arms_reach():
    """The report's own scenario: without the map the fixed cell's hit lies outside the
    margin the map asks for (at the edge of the arm's reach); with it the hit keeps the
    margin and the arm's IK finds it."""
    params = Params()
    from drake_tt.planning.ball_program import BallRequest

    request = BallRequest(
        np.array([1.5, 0.5, 0.25, -4.0, 0.0, 3.0, 0.0, 0.0, 0.0]), np.array([1.2, -0.5]), 0.4
    )
    kinematics = ArmKinematics(FIXED)
    blind = plan_ball(request, params, options=PlannerOptions.for_cell(FIXED, reach=None))
    assert blind.status == "solved"
    h = blind.hit
    assert cell_reach(FIXED).margin(h.racket_position, h.elevation, h.azimuth)[0] < 0.02 - 1e-3
    aware = plan_ball(request, params, options=PlannerOptions.for_cell(FIXED))
    assert aware.hit is not None and not aware.out_of_reach
    hit = aware.hit
    margin = cell_reach(FIXED).margin(hit.racket_position, hit.elevation, hit.azimuth)[0]
    assert margin >= 0.02 - 1e-6
    assert hit_configuration(kinematics, hit) is not None


def test_the_build_command_reproduces_the_shipped_nodes():
    """A few nodes rebuilt by the build command's inverse kinematics give the shipped
    map's values there (the map is the command's output, not hand-made)."""
    shipped = ReachMap.load(FIXED.model_path(FIXED.reach_map))
    spec = GridSpec(
        r=(0.76, 0.96, 0.04), h=(0.40, 0.45, 0.05), beta_deg=(-20.0, 0.0, 20.0),
        elevation_deg=(0.0, 10.0, 10.0),
    )  # fmt: skip
    small = build_reach_map("kr6", spec, workers=1)
    idx = [np.searchsorted(np.round(shipped_axis, 9), np.round(axis, 9))
           for shipped_axis, axis in zip(
               (shipped.r, shipped.h, shipped.beta, shipped.elevation),
               (small.r, small.h, small.beta, small.elevation), strict=True)]  # fmt: skip
    reached_small = small.residual <= REACHED_M
    reached_shipped = shipped.residual[np.ix_(*idx)] <= REACHED_M
    assert reached_small.any() and (~reached_small).any()  # the grid spans the edge
    assert np.mean(reached_small == reached_shipped) >= 0.95


@pytest.mark.parametrize("name", ["kr6", "tests/cells/kr6_shifted.yaml"])
def test_a_fixed_arms_map_is_placed_where_the_plant_puts_its_base(name):
    """Without a rail the map is placed from the cell's base pose, without building a
    plant; that is where the plant's weld puts the arm's base frame."""
    from drake_tt.robot.scene import ArmKinematics

    cell = load_cell(str(ROOT / name) if name.endswith(".yaml") else name)
    placed = cell_reach(cell)
    kinematics = ArmKinematics(cell)
    context = kinematics.plant.CreateDefaultContext()
    base = kinematics.plant.GetFrameByName(cell.base_frame, kinematics.robot[-1])
    X = base.CalcPoseInWorld(context)
    assert np.allclose(placed.base_position, X.translation(), atol=1e-12)
    assert np.allclose(placed.base_rotation, X.rotation().matrix(), atol=1e-12)
