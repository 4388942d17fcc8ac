"""`drake-tt evaluate` on one local Ray (started once for this file): one JSON line per
shot carrying its settings, a re-run resumes only with the same settings (another run's
OUT is refused untouched), a worker killed mid-shot loses nothing, error lines are
played again on resume, and the summary equals a direct single-process run."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from drake_tt.app.cli import main
from drake_tt.core.params import Params
from drake_tt.evaluation.evaluate import CRASH_HOOK, RESULTS_FILE, read_results, shot_outcome
from drake_tt.evaluation.real_shots import data_path, load_shots
from drake_tt.robot.cell import load_cell
from drake_tt.robot.scene import ArmKinematics

ray = pytest.importorskip("ray")

SAMPLE, SEED = 5, 7


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    """One local Ray for the file (its start costs seconds); evaluate uses it."""
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _evaluate(out, *extra, sample=SAMPLE, workers=2):
    return main(["evaluate", "--data", "rallies", "--sample", str(sample), "--seed", str(SEED),
                 "--out", str(out), "--workers", str(workers), "--no-progress",
                 *extra])  # fmt: skip


@pytest.fixture(scope="module")
def played(tmp_path_factory):
    """A run of SAMPLE shots, by the shipped set's name from a folder without data."""
    folder = tmp_path_factory.mktemp("evaluate")
    out = folder / "run"
    with pytest.MonkeyPatch.context() as patch:
        patch.chdir(folder)
        assert _evaluate(out) == 0
    return out


def _copy(played, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(played, out)
    return out


def _snapshot(out):
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


def test_results_stream_and_match_a_direct_run(played):
    rows = read_results(played / RESULTS_FILE)
    shots = load_shots("rallies", SAMPLE, SEED)
    assert sorted(r["shot_id"] for r in rows) == sorted(s.id for s in shots)
    assert len({r["worker"] for r in rows}) == 2  # both workers played
    settings = json.loads((played / "settings.json").read_text())
    for row in rows:
        assert {"incoming", "status", "reason", "legal", "landing", "wall_s"} <= set(row)
        assert "retries" not in row and row["volume_retries"] >= 0  # not the flag's name
        assert row["settings_hash"] == settings["hash"][:16]
        assert (row["cell"], row["target"], row["flight_time_s"], row["noise_m"]) == (
            "kr6", [0.9, 0.0], 0.45, 0.0)  # fmt: skip
    # The summary equals the same shots played directly, in this process.
    kinematics, params = ArmKinematics(load_cell("kr6")), Params()
    direct = {s.id: shot_outcome(kinematics, params, s.state, (0.9, 0.0), 0.45) for s in shots}
    for row in rows:
        mine = direct[row["shot_id"]]
        assert (row["status"], row["legal"]) == (mine["status"], mine["legal"])
        if mine["landing"] is not None:
            np.testing.assert_allclose(row["landing"], mine["landing"], atol=1e-9)
    summary = json.loads((played / "summary.json").read_text())
    assert summary["shots"] == SAMPLE and summary["legal"] == sum(
        m["legal"] for m in direct.values()
    )
    assert summary["settings_hash"] == settings["hash"]
    assert (played / "summary.png").stat().st_size > 10_000


def test_the_same_settings_resume_and_play_nothing(played, tmp_path, capsys):
    out = _copy(played, tmp_path)
    capsys.readouterr()
    assert _evaluate(out, "--data", str(data_path("rallies"))) == 0  # the same bytes
    assert "0 played now" in capsys.readouterr().out
    assert len(read_results(out / RESULTS_FILE)) == SAMPLE


@pytest.mark.parametrize(
    "flag, change",
    [
        ("--target", ["--target", "0.5,0.1"]),
        ("--time", ["--time", "0.5"]),
        ("--noise-mm", ["--noise-mm", "3"]),
        ("--compute-ms", ["--compute-ms", "20"]),
        ("--cell", ["--cell", "kr6_rail"]),
        ("--params", ["--params", "long_pips"]),
        ("--seed", ["--seed", "8"]),
        ("--data", ["--data", "serves"]),
    ],
)
def test_other_settings_are_refused_and_nothing_is_touched(played, tmp_path, capsys,
                                                           flag, change):  # fmt: skip
    out = _copy(played, tmp_path)
    before = _snapshot(out)
    capsys.readouterr()
    assert _evaluate(out, *change) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"drake-tt: error: {flag}:"), err
    assert "played with" in err and "this run has" in err
    assert _snapshot(out) == before


def test_a_garbage_line_and_a_missing_newline_lose_nothing(played, tmp_path, capsys):
    out = _copy(played, tmp_path)
    path = out / RESULTS_FILE
    lines = path.read_text().splitlines()
    # A garbage line in the middle, and the last line (one shot dropped, to be played
    # again) without its newline.
    path.write_text("\n".join([lines[0], "garbage{", *lines[1:-1]]))
    capsys.readouterr()
    assert _evaluate(out) == 0
    captured = capsys.readouterr()
    assert "1 played now" in captured.out and "line 2 (not JSON)" in captured.err
    rows = read_results(path)
    assert sorted(r["shot_id"] for r in rows) == sorted(json.loads(x)["shot_id"] for x in lines)
    assert "garbage{" in path.read_text().splitlines()  # skipped, never cut


def test_a_killed_worker_loses_nothing(tmp_path, monkeypatch):
    shots = load_shots("rallies", 3, SEED)
    once, always = shots[0].id, shots[1].id
    marker = tmp_path / "crashed"
    monkeypatch.setenv(CRASH_HOOK, f"{once}:{marker},{always}")
    out = tmp_path / "run"
    assert _evaluate(out, "--retries", "1", sample=3) == 0
    rows = {r["shot_id"]: r for r in read_results(out / RESULTS_FILE)}
    assert set(rows) == {s.id for s in shots}  # every shot has its line
    assert marker.exists() and rows[once]["status"] != "error"  # died once, retried
    assert rows[always]["status"] == "error" and "Error" in rows[always]["reason"]
    assert "\x1b" not in rows[always]["reason"]  # no colour codes
    summary = json.loads((out / "summary.json").read_text())
    assert summary["errors"] == 1


def test_every_shot_erroring_exits_non_zero_and_errors_are_played_on_resume(
    tmp_path, monkeypatch, capsys
):
    shots = load_shots("rallies", 2, SEED)
    monkeypatch.setenv(CRASH_HOOK, ",".join(str(s.id) for s in shots))
    out = tmp_path / "run"
    capsys.readouterr()
    assert _evaluate(out, "--retries", "0", sample=2, workers=1) == 1
    captured = capsys.readouterr()
    assert "every shot played failed" in captured.err and "Traceback" not in captured.out
    assert {r["status"] for r in read_results(out / RESULTS_FILE)} == {"error"}
    monkeypatch.delenv(CRASH_HOOK)
    assert _evaluate(out, sample=2, workers=1) == 0
    assert "2 played now" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert summary["shots"] == 2 and summary["errors"] == 0


def test_noise_classifies_the_incoming_ball_as_without_it():
    """A ball that misses the table, or that the arm cannot meet, is classified the same
    with camera noise (not counted as a failed playable shot)."""
    from drake_tt.planning.ball_program import BallRequest, PlannerOptions, plan_ball

    kinematics, params = ArmKinematics(load_cell("kr6")), Params()
    options = PlannerOptions.for_cell(kinematics.cell)
    balls = {}
    for shot in load_shots("rallies", 100, SEED):  # ball plans only: cheap (40 held no
        # invalid ball under the calibrated flight model)
        plan = plan_ball(
            BallRequest(shot.state, np.array([0.9, 0.0]), 0.45), params, options=options
        )
        kind = "away" if plan.out_of_reach else "invalid" if plan.hit is None else "ok"
        balls.setdefault(kind, shot)
    assert {"invalid", "away"} <= set(balls)  # the sample holds both kinds
    for kind in ("invalid", "away"):
        shot = balls[kind]
        plain = shot_outcome(kinematics, params, shot.state, (0.9, 0.0), 0.45)
        noisy = shot_outcome(kinematics, params, shot.state, (0.9, 0.0), 0.45, noise_m=3e-3)
        assert plain["incoming_invalid"] == (kind == "invalid")
        for key in ("incoming_invalid", "out_of_reach", "legal", "status"):
            assert noisy[key] == plain[key], (shot.id, key)


# -- rallies ---------------------------------------------------------------------------


def _rallies(out, *extra):
    return main(["evaluate", "--rallies", "1", "--max-shots", "1", "--compute-ms", "20",
                 "--out", str(out), "--workers", "1", "--no-progress", *extra])  # fmt: skip


def test_rallies_stream_one_line_each_resume_and_refuse_other_settings(tmp_path, capsys):
    from jsonschema import Draft202012Validator

    from drake_tt.evaluation.rallies import RESULTS_FILE as RALLIES
    from drake_tt.evaluation.rallies import SUMMARY_FILE, RallyRunConfig, legal_serves

    out = tmp_path / "rallies"
    assert _rallies(out) == 0
    lines = (out / RALLIES).read_text().splitlines()
    assert len(lines) == 1
    row, summary = json.loads(lines[0]), json.loads((out / SUMMARY_FILE).read_text())
    schemas = Path(__file__).resolve().parent.parent / "docs" / "schema"
    for document, kind in ((row, "rally_row"), (summary, "rally_summary")):
        schema = json.loads((schemas / f"{kind}.schema.json").read_text())
        Draft202012Validator(schema).validate(document)
    (first,), _ = legal_serves(RallyRunConfig(out=str(out), rallies=1))
    assert row["status"] == "played" and row["serve_id"] == first.id
    assert summary["rallies"] == 1 and summary["histogram"] == {str(row["length"]): 1}
    assert summary["serves"]["legal"] == 1
    before = (out / RALLIES).read_bytes()
    capsys.readouterr()
    assert _rallies(out) == 0
    assert "0 played now" in capsys.readouterr().out
    assert (out / RALLIES).read_bytes() == before
    assert _rallies(out, "--reality") == 2  # other settings: refused, nothing touched
    assert "reality" in capsys.readouterr().err and (out / RALLIES).read_bytes() == before
    assert main(["evaluate", "--rallies", "1", "--data", "rallies", "--out", str(out)]) == 2
    assert main(["evaluate", "--data", "rallies", "--reality", "--out", str(out)]) == 2
