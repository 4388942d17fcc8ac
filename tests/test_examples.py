"""Every example runs in its quick form, writes its files, and shows its behaviour."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"

# The gallery's figures (docs/gallery.md), held to about 5 % of their printed values.
DOCUMENTED = 0.05


def run_example(name, out, *args):
    result = subprocess.run(
        [sys.executable, str(EXAMPLES / name), "--out", str(out), *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert result.returncode == 0, result.stdout + result.stderr
    return result.stdout


def test_scene_screenshot_writes_the_replay(tmp_path):
    run_example("scene_screenshot.py", tmp_path, "--no-png")
    assert (tmp_path / "scene.html").stat().st_size > 100_000


def test_every_example_takes_quick():
    for script in sorted(EXAMPLES.glob("*.py")):
        result = subprocess.run(
            [sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120
        )
        assert result.returncode == 0 and "--quick" in result.stdout, script.name


def test_fig5_sidespin_curves_left(tmp_path):
    out = run_example("fig5_sidespin.py", tmp_path, "--quick")
    data = json.loads((tmp_path / "fig5_sidespin.json").read_text())
    assert data["final_y_spin_m"] < -0.01 and abs(data["final_y_plain_m"]) < 1e-9
    # docs/gallery.md: 9.2 cm after 0.45 s with omega_z = 150 rad/s (`python
    # examples/fig5_sidespin.py --quick`: 0.0923 m; the old constant lift k_M = 0.001: 5.7 cm).
    assert -data["deflection_m"] == pytest.approx(0.092, rel=DOCUMENTED)
    assert "to the left" in out and (tmp_path / "fig5_sidespin.png").stat().st_size > 20_000


def test_fig6_backspin_lob_reverses_at_the_bounce(tmp_path):
    run_example("fig6_backspin_lob.py", tmp_path, "--quick")
    data = json.loads((tmp_path / "fig6_backspin_lob.json").read_text())
    assert data["vx_before_m_s"] < 0 < data["vx_after_m_s"]
    assert data["peak_heights_m"][1] < data["peak_heights_m"][0]
    # docs/gallery.md: v_x -0.98 -> +0.50 m/s; bounces 53 -> 39 -> 29 cm (`python
    # examples/fig6_backspin_lob.py --quick`: -0.980 -> +0.504, 53.1, 39.1, 28.8 cm; the old
    # defaults, constant lift and e_t = 0.909: -1.04 -> +0.42, 53, 37, 27 cm).
    assert data["vx_before_m_s"] == pytest.approx(-0.98, rel=DOCUMENTED)
    assert data["vx_after_m_s"] == pytest.approx(0.50, rel=DOCUMENTED)
    assert data["peak_heights_m"] == pytest.approx([0.53, 0.39, 0.29], rel=DOCUMENTED)
    assert (tmp_path / "fig6_backspin_lob.png").exists()


def test_fig7_vertical_racket_up_and_down(tmp_path):
    run_example("fig7_vertical_racket.py", tmp_path, "--quick")
    data = json.loads((tmp_path / "fig7_vertical_racket.json").read_text())
    assert data["topspin"]["vz_after_m_s"] > 0 > data["backspin"]["vz_after_m_s"]
    # docs/gallery.md: topspin leaves upwards (v_z +1.79 m/s), backspin downwards (-2.30 m/s)
    # (`python examples/fig7_vertical_racket.py --quick`).
    assert data["topspin"]["vz_after_m_s"] == pytest.approx(1.79, rel=DOCUMENTED)
    assert data["backspin"]["vz_after_m_s"] == pytest.approx(-2.30, rel=DOCUMENTED)
    assert (tmp_path / "fig7_vertical_racket.png").exists()


def test_fig2_3_contact_modes(tmp_path):
    run_example("fig2_3_contact_modes.py", tmp_path, "--quick")
    data = json.loads((tmp_path / "fig2_3_contact_modes.json").read_text())
    assert data["events"] == ["table", "racket", "table"]
    assert data["phases"] == ["incoming", "approach", "return", "descent"]
    assert data["closed_loop_landing_error_m"] < 0.05


def test_wide_ball_out_of_reach_for_kr6_returned_by_the_rail(tmp_path):
    out = run_example("wide_ball_rail.py", tmp_path)  # with its two replays
    data = json.loads((tmp_path / "wide_ball.json").read_text())
    fixed, rail = data["kr6"], data["kr6_rail"]
    assert fixed["out_of_reach"] and "out of reach" in fixed["message"]
    assert rail["status"] == "solved" and rail["legal"]
    assert rail["joint_names"][0] == "joint_rail" and rail["carriage_max_m"] > 0.5
    assert np.linalg.norm(np.array(rail["landing"]) - [0.9, -0.3]) < 0.01
    for cell in ("kr6", "kr6_rail"):
        assert (tmp_path / f"wide_ball_{cell}.html").stat().st_size > 100_000
    assert "carriage travels" in out


def test_fig8_10_spin_returns(tmp_path):
    out = run_example("fig8_10_spin_returns.py", tmp_path, "--quick")
    rows = {r["scenario"]: r for r in json.loads((tmp_path / "demo.json").read_text())["rows"]}
    top, back = rows["topspin"], rows["backspin"]
    assert top["closed_loop_elevation_deg"] < 0 < back["closed_loop_elevation_deg"]
    # docs/gallery.md: at omega_y = -/+250 rad/s topspin is met with a closed face (-6.4 deg),
    # backspin with an open one (+36.7 deg); 0.0 / 0.8 mm to the target, 0.4 / 0.4 mm to the
    # plan (`python examples/fig8_10_spin_returns.py --quick`; the old constant lift and
    # e_t = 0.909: -7.2 / +37.7 deg).
    assert top["closed_loop_elevation_deg"] == pytest.approx(-6.4, abs=0.2)
    assert back["closed_loop_elevation_deg"] == pytest.approx(36.7, rel=DOCUMENTED)
    for row in (top, back):
        assert row["planned_elevation_deg"] == pytest.approx(
            row["closed_loop_elevation_deg"], abs=0.05
        )
        assert row["landing_plan_error_m"] < 0.003 and row["landing_target_error_m"] < 0.003
    assert "open face" in out and (tmp_path / "spin_experiment.png").exists()


@pytest.mark.parametrize("quick", [True])
def test_spin_sweep_is_monotonic(tmp_path, quick):
    run_example("spin_sweep.py", tmp_path, "--quick")
    data = json.loads((tmp_path / "spin_sweep.json").read_text())
    assert data["monotonic"] and all(s == "solved" for s in data["status"])
    assert len(data["spin_rad_s"]) >= 5 and (tmp_path / "spin_sweep.png").exists()
    # docs/gallery.md: from +36.7 deg (heavy backspin, 250 rad/s) to -6.4 deg (heavy topspin)
    # (`python examples/spin_sweep.py --quick`; the old constant lift and e_t = 0.909: +37.7 /
    # -7.2 deg).
    assert data["spin_rad_s"][0] == 250 and data["spin_rad_s"][-1] == -250
    assert data["elevation_deg"][0] == pytest.approx(36.7, rel=DOCUMENTED)
    assert data["elevation_deg"][-1] == pytest.approx(-6.4, rel=DOCUMENTED)


def test_player_diagram_is_drawn_by_drake(tmp_path):
    run_example("player_diagram.py", tmp_path, "--quick")
    dot = (tmp_path / "player_diagram.dot").read_text()
    assert "camera" in dot and "estimator" in dot and "planner" in dot


def test_rally_example_plays_and_writes_its_files(tmp_path):
    out = run_example("rally.py", tmp_path, "--quick")
    data = json.loads((tmp_path / "rally_example.json").read_text())
    assert data["hitters"][:1] == ["a"] and "shots landed" in out
    assert (tmp_path / "rally.png").stat().st_size > 10_000
    assert (tmp_path / "rally.html").stat().st_size > 100_000
