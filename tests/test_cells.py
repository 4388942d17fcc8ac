"""Robot cells are data: a second cell plans, simulates and replays with no code change;
bad cells are one-line errors; the models agree with the one source of geometry."""

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from drake_tt.app.cli import main
from drake_tt.core.params import Params
from drake_tt.robot.cell import CellError, load_cell, models_dir, shipped_cells
from drake_tt.robot.scene import ArmKinematics

SHIFTED = Path(__file__).resolve().parent / "cells" / "kr6_shifted.yaml"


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
        ("name: [1, 2]\n", "not a valid cell"),
        ("bogus: 3\n", "not a valid cell"),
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
