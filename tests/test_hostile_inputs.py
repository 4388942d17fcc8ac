"""Inputs a hostile user tried after the one-line-error work: each is one line on stderr,
exit 2, before any work is done (or, for a value that is allowed, the right answer)."""

import json
import os

import pytest

from drake_tt.app.cli import main
from drake_tt.evaluation.evaluate import camera_seed
from drake_tt.evaluation.real_shots import read_shot_file
from drake_tt.perception.camera import MAX_SEED, CameraConfig
from drake_tt.robot.cell import cell_path

RACKET_CSV = os.path.join(os.path.dirname(__file__), "..", "data", "tt_rackets", "racket_01.csv")
BALL = ["--position", "1.2,0.1,0.3", "--velocity", "-4.5,0,1.5", "--spin", "0,-60,0"]
GOAL = ["--target", "0.9,0", "--time", "0.45"]


def one_line(capsys, argv, *needles):
    code = main(argv)
    out, err = capsys.readouterr()
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("drake-tt: error: "), err
    for needle in needles:
        assert needle in err, err
    return out


def test_fit_refuses_an_out_that_is_its_params_file(tmp_path, capsys):
    params = tmp_path / "my.toml"
    params.write_text("[ball]\ndrag_coefficient = 0.14\n")
    before = params.read_bytes()
    argv = ["fit", "racket", "--data", RACKET_CSV, "--params", str(params), "--out", str(params)]
    one_line(capsys, argv, "--out", "--params")
    assert params.read_bytes() == before


def test_evaluate_refuses_an_empty_out(tmp_path, capsys, monkeypatch):
    pytest.importorskip("ray")
    monkeypatch.chdir(tmp_path)
    one_line(capsys, ["evaluate", "--data", "rallies", "--sample", "1", "--out", ""], "--out")
    assert list(tmp_path.iterdir()) == []


def test_play_refuses_a_plot_it_cannot_write_before_playing(tmp_path, capsys):
    one_line(capsys, ["play", *BALL, *GOAL, "--plot", str(tmp_path / "x.txt")], "--plot", ".png")


@pytest.mark.parametrize("option", ["--html", "--json"])
@pytest.mark.parametrize("spelling", ["/dev//stdout", "/dev/./stdout", "link"])
def test_every_spelling_of_stdout_is_stdout(tmp_path, capsys, monkeypatch, option, spelling):
    monkeypatch.chdir(tmp_path)
    if spelling == "link":
        os.symlink("/dev/stdout", tmp_path / "link")
    argv = ["simulate", "--position", "1,0,0.3", "--velocity", "-1,0,0", option, spelling]
    if option == "--json":  # the document on stdout, nothing else
        assert main(argv) == 0
        out, _ = capsys.readouterr()
        assert json.loads(out)["end"]
    else:  # a replay on stdout is refused (it would have gone to stderr)
        one_line(capsys, argv, "--html", "standard output")


def test_fit_out_on_stdout_is_refused(capsys):
    one_line(capsys, ["fit", "racket", "--data", RACKET_CSV, "--out", "/dev/stdout"], "--out")


def test_a_cell_with_huge_gains_is_one_line(tmp_path, capsys):
    text = cell_path("kr6").read_text().replace("kp: 900.0", "kp: 1.0e300")
    assert "1.0e300" in text
    cell = tmp_path / "stiff.yaml"
    cell.write_text(text)
    one_line(capsys, ["plan", *BALL, *GOAL, "--no-arm", "--cell", str(cell)], "gains.kp")


def test_a_negative_zero_camera_noise_is_zero():
    assert str(CameraConfig(noise_m=-0.0).noise_m) == "0.0"


def test_any_integer_shot_id_gives_a_camera_seed():
    for shot_id in (-1, 0, 7, 2**40, 10**30):
        seed = camera_seed(shot_id)
        assert 0 <= seed <= MAX_SEED and seed == camera_seed(shot_id)
    assert camera_seed(7) == 7


def test_an_integer_too_large_for_a_float_is_skipped_not_a_traceback(tmp_path):
    record = {"id": 1, "pos_x": 0.06, "pos_y": 0.88, "pos_z": 0.52, "vel_x": 0.78,
              "vel_y": -5.55, "vel_z": 0.52, "w_vel_x": 62.8, "w_vel_y": -5.8,
              "w_vel_z": -7.6}  # fmt: skip
    good, huge = dict(record), dict(record, id=2)
    huge["vel_z"] = 10**400
    path = tmp_path / "shots.json"
    path.write_text(json.dumps([good, huge]))
    shots = read_shot_file(path)
    assert [s.id for s in shots.shots] == [1] and sum(shots.skipped.values()) == 1


@pytest.mark.parametrize("reach_map", ["racket.urdf", "garbage.npz"])
def test_a_reach_map_that_is_no_map_is_one_line(tmp_path, capsys, reach_map):
    (tmp_path / "garbage.npz").write_bytes(b"not a zip file at all")
    text = (
        cell_path("kr6")
        .read_text()
        .replace("reach_map: kr6_arm_reach.npz", f"reach_map: {reach_map}")
    )
    assert reach_map in text
    cell = tmp_path / "bad_map.yaml"
    cell.write_text(text)
    one_line(capsys, ["plan", *BALL, *GOAL, "--no-arm", "--cell", str(cell)], "--cell", "reach_map")
