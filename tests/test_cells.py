"""Robot cells are data: a second cell plans, simulates and replays with no code change;
bad cells are one-line errors; the models agree with the one source of geometry."""

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from drake_tt.app.cli import main
from drake_tt.core.params import Params
from drake_tt.robot.cell import CellError, load_cell, models_dir, shipped_cells
from drake_tt.robot.scene import ArmKinematics

SHIFTED = Path(__file__).resolve().parent / "cells" / "kr6_shifted.yaml"
PLAN = ["--position", "1.2,0.1,0.3", "--velocity", "-4.5,0,1.5", "--target", "0.9,-0.3",
        "--time", "0.45"]  # fmt: skip


def test_the_default_cell_is_kr6_and_ships():
    assert "kr6" in shipped_cells()
    cell = load_cell()
    assert cell.name == "kr6" and len(cell.home_q) == 6
    kinematics = ArmKinematics(cell)
    assert kinematics.num_joints == 6 and kinematics.joint_names[0] == "joint_a1"
    assert cell.volume().contains(kinematics.racket_pose(cell.home).translation())


def test_a_shifted_cell_moves_the_whole_arm():
    default, shifted = ArmKinematics(load_cell()), ArmKinematics(load_cell(str(SHIFTED)))
    q = default.home
    offset = shifted.racket_pose(q).translation() - default.racket_pose(q).translation()
    np.testing.assert_allclose(offset, [0.0, 0.25, 0.0], atol=1e-12)
    assert shifted.cell.volume().contains(shifted.racket_pose(q).translation())


def test_a_second_cell_plans_simulates_and_replays(tmp_path):
    out, html = tmp_path / "plan.json", tmp_path / "replay.html"
    code = main(
        [
            "plan", "--cell", str(SHIFTED),
            "--position", "1.2,0.35,0.3", "--velocity", "-4.5,0,1.5", "--spin", "0,-60,0",
            "--target", "0.9,-0.3", "--time", "0.45",
            "--json", str(out), "--html", str(html),
        ]
    )  # fmt: skip
    data = json.loads(out.read_text())
    assert code == 0 and data["status"] == "solved", data["message"]
    racket = np.array(data["hit"]["racket_position"])
    assert 0.25 < racket[1] <= 0.80  # in the shifted volume, beyond the default's centre
    assert data["landing"]["legal"] and data["landing"]["error_m"] < 0.01
    assert html.stat().st_size > 100_000


@pytest.mark.parametrize(
    "text, needle",
    [
        ("name: x\narm_model: nowhere.urdf\nracket_model: racket.urdf\ntable_model: table.urdf\n",
         "arm_model"),
        ("name: [1, 2]\n", "name must be a string"),
        ("bogus: 3\n", "unknown field 'bogus'"),
    ],
)  # fmt: skip
def test_bad_cells_are_one_line_errors(tmp_path, capsys, text, needle):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(CellError, match=needle):
        load_cell(str(path))
    code = main(["simulate", "--position", "1,0,0.3", "--velocity", "-4,0,1", "--cell", str(path)])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "--cell" in err


KR6 = Path(__file__).resolve().parents[1] / "drake_tt" / "robot" / "cells" / "kr6.yaml"
BROKEN_URDF = '<robot name="x"><link name="a"></robot>\n'
NO_JOINTS_URDF = (
    '<robot name="a"><link name="base_link"/><link name="tool0"/><joint name="j" '
    'type="fixed"><parent link="base_link"/><child link="tool0"/></joint></robot>\n'
)


@pytest.mark.parametrize(
    "old, new, needle",
    [
        ("max_racket_speed: 6.0", "max_racket_speed: fast", "max_racket_speed must be a number"),
        ("pedestal_width: 0.35", "pedestal_width: [1]", "pedestal_width must be a number"),
        ("home_q: [-0.3532,", "home_q: [a,", "home_q must be a list of numbers"),
        ("gains: {kp: 900.0,", "gains: {kp: hard,", "gains.kp must be a number"),
        ("gains: {kp: 900.0, kd: 60.0, ki: 0.0}", "gains: 5", "gains must be a mapping"),
        ("  - {x: [-1.85, -1.55],", "  - {x: 1,", "retry_volumes[0].x must be a list"),
        ("name: kr6", "name: [kr6", "not valid YAML"),
        ("racket_frame: racket", "racket_frame: blade", "racket_frame 'blade' is not a frame"),
        ("flange_frame: tool0", "flange_frame: tool9", "flange_frame 'tool9' is not a frame"),
        ("arm_model: kr6_arm.urdf", "arm_model: table.urdf", "base_frame 'base_link' is not a"),
        ("arm_model: kr6_arm.urdf", "arm_model: nojoint.urdf", "arm_model 'nojoint.urdf' has no"),
        ("arm_model: kr6_arm.urdf", "arm_model: broken.urdf", "arm_model 'broken.urdf' does not"),
        ("kp: 900.0", "kp: .nan", "gains must be finite"),
        ("kd: 60.0", "kd: .inf", "gains must be finite"),
        ("home_q: [-0.3532,", "home_q: [-5.3532,", "home_q[0] = -5.3532 is outside joint_a1"),
        ("home_q: [-0.3532,", "home_q: [.nan,", "home_q must be finite"),
        ("base_position: [-2.2,", "base_position: [1e300,", "base_position [1e+300"),
        ("z: [0.0, 0.60]", "z: [0.0, 1e300]", "hitting_volume.z"),
        ("pedestal_width: 0.35", "pedestal_width: -1", "pedestal_width -1.0 is outside"),
    ],
)  # fmt: skip
def test_every_bad_field_is_one_line_naming_it_and_the_file(tmp_path, capsys, old, new, needle):
    text = KR6.read_text()
    assert old in text
    path = tmp_path / "cell.yaml"
    path.write_text(text.replace(old, new, 1))
    (tmp_path / "broken.urdf").write_text(BROKEN_URDF)
    (tmp_path / "nojoint.urdf").write_text(NO_JOINTS_URDF)
    with pytest.raises(CellError, match=re.escape(needle)):
        load_cell(str(path))
    code = main(["plan", *PLAN, "--cell", str(path)])
    out, err = capsys.readouterr()
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and out == "", err
    assert lines[0].startswith(f"drake-tt: error: --cell {path}: ") and needle in lines[0]


def test_the_shipped_cells_pass_the_model_checks():
    from drake_tt.robot.cell import check_models

    for name in shipped_cells():
        check_models(load_cell(name))


def test_unknown_cell_name_lists_the_shipped_ones(capsys):
    code = main(["simulate", "--position", "1,0,0.3", "--velocity", "-4,0,1", "--cell", "nope"])
    assert code == 2 and "kr6" in capsys.readouterr().err


def test_home_pose_of_the_wrong_length_is_refused(tmp_path):
    text = SHIFTED.read_text().replace("home_q: [-0.3532, ", "home_q: [")
    path = tmp_path / "short.yaml"
    path.write_text(text)
    with pytest.raises(CellError, match="home_q has 5 angles for 6 joints"):
        ArmKinematics(load_cell(str(path)))


# -- one source of geometry: the URDFs agree with drake_tt.core.params ------------------


def _urdf(name):
    return ET.parse(str(models_dir() / name)).getroot()


def test_table_urdf_matches_the_geometry():
    g = Params().geometry
    root = _urdf("table.urdf")
    sizes = [s for link in root.iter("link") for box in link.iter("box")
             for s in [[float(v) for v in box.get("size").split()]]]  # fmt: skip
    assert [g.length, g.width, g.thickness] in sizes, sizes  # the playing top
    net_span = g.width + 2 * g.net_overhang
    assert any(abs(s[1] - net_span) < 1e-9 and abs(s[2] - g.net_height) < 1e-9 for s in sizes)
    legs = [
        (float(o.get("xyz").split()[2]), s)
        for link in root.iter("link")
        for o, b in zip(link.iter("origin"), link.iter("box"), strict=True)
        for s in [[float(v) for v in b.get("size").split()]]
        if s[0] == s[1] and s[2] > 0.5
    ]  # fmt: skip
    assert len(legs) >= 4
    for z, size in legs:  # the legs stand on the floor and carry the top
        assert z - 0.5 * size[2] == pytest.approx(g.floor_height, abs=1e-9)
        assert z + 0.5 * size[2] == pytest.approx(-g.thickness, abs=1e-9)


def test_racket_urdf_matches_the_blade_radius():
    root = _urdf("racket.urdf")
    radii = [float(c.get("radius")) for c in root.iter("cylinder")]
    assert Params().racket.radius in radii, radii
