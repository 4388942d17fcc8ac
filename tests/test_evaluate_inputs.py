"""`drake-tt evaluate` against hostile input, all refused before Ray starts: one line on
standard error naming the flag, exit 2, nothing written. Also the results file's reader
and writer (bad lines skipped and kept, a missing newline added, NaN as null) and the
data file's checks."""

import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from drake_tt.app.cli import main
from drake_tt.core.geometry import check_target
from drake_tt.core.params import TableGeometry
from drake_tt.evaluation.evaluate import (
    RESULTS_FILE,
    dump_row,
    prepare_for_append,
    scan_results,
    volume_retries,
)
from drake_tt.evaluation.real_shots import STATE_FIELDS, data_path, read_shot_file

GOOD = {"id": 1, "pos_x": 0.06, "pos_y": 0.88, "pos_z": 0.52, "vel_x": 0.78, "vel_y": -5.55,
        "vel_z": 0.52, "w_vel_x": 62.8, "w_vel_y": -5.8, "w_vel_z": -7.6}  # fmt: skip


def _run(capsys, *args, out=None, data=None):
    argv = ["evaluate", "--data", str(data or data_path("rallies")), "--sample", "2",
            "--out", str(out), "--workers", "1", "--no-progress", *args]  # fmt: skip
    code = main(argv)
    captured = capsys.readouterr()
    return code, captured.err, captured.out


def _one_line(capsys, flag, *args, out, data=None, contains=()):
    code, err, stdout = _run(capsys, *args, out=out, data=data)
    assert code == 2, err
    assert err.count("\n") == 1 and flag in err and "Traceback" not in err, err
    for text in contains:
        assert text in err, err
    assert stdout == ""
    return err


def _write(path, text):
    path.write_text(text)
    return path


# Data files: one line naming --data, never a traceback.
BAD_DATA = {
    "malformed": '[{"id": 1,',
    "dict_root": json.dumps({"id": 1}),
    "numbers": "[1, 2, 3]",
    "no_vel_y": json.dumps([{k: v for k, v in GOOD.items() if k != "vel_y"}]),
    "no_w_vel_z": json.dumps([{k: v for k, v in GOOD.items() if k != "w_vel_z"}]),
    "no_id": json.dumps([{k: v for k, v in GOOD.items() if k != "id"}]),
    "string_value": json.dumps([{**GOOD, "pos_z": "high"}]),
    "duplicate_id": json.dumps([GOOD, GOOD]),
    "empty": "[]",
    "only_away": json.dumps([{**GOOD, "vel_y": 5.0}]),
}


@pytest.mark.parametrize("case", sorted(BAD_DATA))
def test_a_bad_data_file_is_one_line(tmp_path, capsys, case):
    data = _write(tmp_path / "shots.json", BAD_DATA[case])
    out = tmp_path / "out"
    _one_line(capsys, "--data", out=out, data=data)
    assert not out.exists()  # nothing written, no summary.png claimed


def test_a_binary_data_file_is_one_line(tmp_path, capsys):
    data = tmp_path / "shots.json"
    data.write_bytes(bytes(range(256)) * 4)
    _one_line(capsys, "--data", out=tmp_path / "out", data=data, contains=("UTF-8",))


def test_non_finite_records_are_counted_not_dropped_silently(tmp_path):
    records = [GOOD, {**GOOD, "id": 2, "vel_y": math.nan}, {**GOOD, "id": 3, "pos_x": math.inf}]
    path = _write(tmp_path / "shots.json", json.dumps(records))
    found = read_shot_file(path)
    assert [s.id for s in found.shots] == [1]
    assert found.skipped == {"non-finite vel_y": 1, "non-finite pos_x": 1}
    assert found.records == 3


def test_nan_is_written_as_null_and_named():
    line = dump_row({"shot_id": 1, "landing": [0.1, math.nan], "target_error_m": math.inf})

    def refuse(token):
        raise ValueError(token)

    row = json.loads(line, parse_constant=refuse)  # strict JSON: no bare NaN or Infinity
    assert row["landing"] == [0.1, None] and row["target_error_m"] is None
    assert row["non_finite"] == ["landing[1]", "target_error_m"]


def test_shipped_sets_load_by_name_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    for name, towards in (("rallies", 11999), ("serves", 2704)):
        found = read_shot_file(data_path(name))
        assert len(found.shots) == towards and set(STATE_FIELDS) <= set(GOOD)


# The results file: bad lines skipped and kept, a missing newline added.


def test_a_garbage_line_in_the_middle_keeps_every_valid_line(tmp_path):
    path = tmp_path / RESULTS_FILE
    lines = ['{"shot_id": 1, "status": "solved", "legal": true}', "garbage{",
             '{"shot_id": 2, "status": "failed", "legal": false}', "42", '{"foo": 1}',
             '{"shot_id": 3, "status": "solved", "legal": true}']  # fmt: skip
    text = "\n".join(lines) + "\n"
    path.write_text(text)
    rows, bad = scan_results(path)
    assert [r["shot_id"] for r in rows] == [1, 2, 3]
    assert [n for n, _ in bad] == [2, 4, 5]
    prepare_for_append(path)
    assert path.read_text() == text  # nothing cut


def test_a_last_line_without_its_newline_gets_one(tmp_path):
    path = tmp_path / RESULTS_FILE
    path.write_text('{"shot_id": 1, "status": "solved", "legal": true}\n'
                    '{"shot_id": 2, "status": "solved", "legal": true}')  # fmt: skip
    prepare_for_append(path)
    with open(path, "a") as f:
        f.write('{"shot_id": 3, "status": "solved", "legal": true}\n')
    assert [r["shot_id"] for r in scan_results(path)[0]] == [1, 2, 3]


def test_a_torn_last_line_is_cut(tmp_path):
    path = tmp_path / RESULTS_FILE
    path.write_text('{"shot_id": 1, "status": "solved", "legal": true}\n{"shot_id": 2, "sta')
    rows, bad = scan_results(path)
    assert [r["shot_id"] for r in rows] == [1] and bad == [(2, "a torn last line")]
    prepare_for_append(path)
    assert path.read_text() == '{"shot_id": 1, "status": "solved", "legal": true}\n'


def test_volume_retries_reads_the_old_and_the_new_field():
    assert volume_retries({"volume_retries": 2}) == 2
    assert volume_retries({"retries": 1}) == 1  # lines written before the rename
    assert volume_retries({}) == 0


# Options and OUT.


def test_a_target_off_the_opponents_half_is_refused_by_every_command(tmp_path, capsys):
    with pytest.raises(ValueError, match="^target "):
        check_target(np.array([-0.9, 0.0]), TableGeometry())
    evaluate_err = _one_line(capsys, "--target", "--target", "-0.9,0", out=tmp_path / "out")
    ball = ["--position", "1.2,0.1,0.3", "--velocity", "-4,0,1.5", "--target", "-0.9,0",
            "--time", "0.45"]  # fmt: skip
    messages = {evaluate_err}
    for command in (["plan", "--no-arm"], ["play"]):
        assert main([*command, *ball]) == 2
        messages.add(capsys.readouterr().err)
    assert len(messages) == 1, messages  # one check, one message
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("seed", ["-1", str(2**63)])
def test_a_negative_or_huge_seed_is_one_line(tmp_path, capsys, seed):
    _one_line(capsys, "--seed", "--seed", seed, out=tmp_path / "out")


def test_out_that_is_a_file_or_unwritable_is_one_line(tmp_path, capsys):
    a_file = _write(tmp_path / "file", "x")
    _one_line(capsys, "--out", out=a_file)
    _one_line(capsys, "--out", out=a_file / "below")
    _one_line(capsys, "--out", out="/proc/drake_tt_evaluate")
    folder = tmp_path / "out"
    (folder / RESULTS_FILE).mkdir(parents=True)
    _one_line(capsys, "--out", out=folder)


@pytest.mark.parametrize("content", ["42\n", '{"foo": 1}\n', '{"shot_id": 5, "status": "x"'])
def test_results_without_their_settings_are_refused_untouched(tmp_path, capsys, content):
    out = tmp_path / "out"
    out.mkdir()
    path = _write(out / RESULTS_FILE, content)
    _one_line(capsys, "--out", out=out, contains=("settings.json",))
    assert path.read_text() == content and sorted(os.listdir(out)) == [RESULTS_FILE]


def test_a_cell_the_workers_cannot_build_is_refused_before_ray(tmp_path, capsys):
    from drake_tt.robot.cell import cell_path

    text = cell_path("kr6").read_text().replace("racket_frame: racket", "racket_frame: nowhere")
    cell = _write(tmp_path / "bad_frame.yaml", text)
    started = time.perf_counter()
    _one_line(capsys, "--cell", "--cell", str(cell), out=tmp_path / "out")
    assert time.perf_counter() - started < 20.0  # no Ray started, no shot played
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("address", ["bogus", "auto", "127.0.0.1:1", "localhost:99999"])
def test_a_bad_address_is_one_line_within_seconds(tmp_path, address):
    """In a process of its own: a Ray that another test started in this one would be
    found by "auto" (ray.init joins the Ray already running in the process)."""
    pytest.importorskip("ray")
    env = {**os.environ, "RAY_TMPDIR": str(tmp_path / "ray")}  # "auto" finds no cluster here
    env.pop("RAY_ADDRESS", None)
    argv = ["evaluate", "--data", "rallies", "--sample", "2", "--out", str(tmp_path / "out"),
            "--workers", "1", "--no-progress", "--address", address]  # fmt: skip
    started = time.perf_counter()
    run = subprocess.run(
        [sys.executable, "-m", "drake_tt", *argv], capture_output=True, text=True, env=env,
        cwd=tmp_path, timeout=60,
    )  # fmt: skip
    elapsed = time.perf_counter() - started
    assert run.returncode == 2, run.stderr
    assert run.stderr.count("\n") == 1 and "--address" in run.stderr, run.stderr
    assert "Traceback" not in run.stderr and run.stdout == ""
    assert elapsed < 15.0  # a fresh interpreter's imports included
