"""Hostile input to ``drake-tt``: one line and exit 2 before any work, no traceback, no
solver noise on stdout, JSON that always parses (issue 10's reproductions), and a
property-based sweep over random and extreme input."""

import contextlib
import io
import json
import math
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from drake_tt.app.cli import main

BALL = ["--position", "1.2,0.1,0.3", "--velocity", "-4.5,0,1.5"]
PLAN = ["plan", "--no-arm", *BALL, "--spin", "0,-60,0", "--target", "0.9,-0.3", "--time", "0.45"]


def run_cli(args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


def strict_json(text):
    """json.loads that refuses NaN and Infinity (not JSON)."""

    def refuse(token):
        raise ValueError(f"{token} is not JSON")

    return json.loads(text, parse_constant=refuse)


def one_line_error(code, err, flag):
    lines = err.strip().splitlines()
    return code == 2 and len(lines) == 1 and flag in lines[0] and "Traceback" not in err


@pytest.fixture
def folder(tmp_path):
    (tmp_path / "dir").mkdir()
    (tmp_path / "binary.toml").write_bytes(bytes(range(256)) * 8)
    return tmp_path


@pytest.mark.parametrize(
    "extra, flag",
    [
        (["--json", "{dir}"], "--json"),
        (["--json", "/proc/x.json"], "--json"),
        (["--json", "/sys/x.json"], "--json"),
        (["--html", "/proc/x.html"], "--html"),
        (["--json", ""], "--json"),
        (["--json", "{dir}/missing/x.json"], "--json"),
        (["--params", "{dir}"], "--params"),
        (["--params", "{binary}"], "--params"),
    ],
)
@pytest.mark.parametrize("command", ["simulate", "plan"])
def test_bad_paths_fail_before_any_work(folder, command, extra, flag):
    extra = [e.format(dir=folder / "dir", binary=folder / "binary.toml") for e in extra]
    args = ["simulate", *BALL] if command == "simulate" else list(PLAN)
    started = time.perf_counter()
    code, out, err = run_cli([*args, *extra])
    assert one_line_error(code, err, flag), err
    assert out == ""  # nothing was planned or written
    assert time.perf_counter() - started < 2.0
    assert sorted(p.name for p in (folder / "dir").iterdir()) == []


@pytest.mark.parametrize(
    "extra, flag",
    [
        (["--velocity", "-100,0,0"], "--velocity"),
        (["--velocity", "-1e300,0,0"], "--velocity"),
        (["--spin", "0,1e300,0"], "--spin"),
        (["--spin", "0,5000,0", "--duration", "60", "--sample-rate", "100000"], "--spin"),
        (["--duration", "60", "--sample-rate", "100000"], "--sample-rate"),
        (
            [
                "--racket-position",
                "-1.5,0,0.3",
                "--racket-normal",
                "1,0,0",
                "--racket-velocity",
                "20,0,0",
            ],
            "--racket-velocity",
        ),
        (["--racket-time", "0.3"], "--racket-time"),
        (["--position", "1e300,0,0.3"], "--position"),  # found by the property test
    ],
)
def test_unresolvable_speeds_and_sizes_are_refused(extra, flag):
    base = ["simulate"] + ([] if "--position" in extra else ["--position", "1.2,0.1,0.3"])
    if "--velocity" not in extra:
        base += ["--velocity", "-4.5,0,1.5"]
    started = time.perf_counter()
    code, _, err = run_cli([*base, *extra])
    assert one_line_error(code, err, flag), err
    assert time.perf_counter() - started < 2.0


def test_target_on_the_robots_half_is_bad_input():
    args = [a if a != "0.9,-0.3" else "-0.9,0" for a in PLAN]
    code, _, err = run_cli(args)
    assert one_line_error(code, err, "--target"), err


def _process(args, **kwargs):
    return subprocess.run(
        [sys.executable, "-m", "drake_tt", *args],
        capture_output=True,
        text=True,
        timeout=120,
        **kwargs,
    )


def test_solver_messages_never_reach_stdout(tmp_path):
    """IPOPT reads ``ipopt.opt`` in the working folder: with ``print_level 5`` there it
    prints its iteration log from native code to file 1. Stdout must still be exactly the
    JSON document, and the log must reach stderr (so the solver did print)."""
    (tmp_path / "ipopt.opt").write_text("print_level 5\n")
    result = _process([*PLAN, "--solver", "ipopt", "--json", "-"], cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    data = strict_json(result.stdout)  # stdout is exactly one JSON document
    assert data["status"] == "solved" and data["solver"] == "ipopt"
    assert "This is Ipopt version" in result.stderr and "iter" in result.stderr
    assert "Ipopt" not in result.stdout


def test_closed_pipe_ends_quietly():
    command = [
        sys.executable,
        "-m",
        "drake_tt",
        "simulate",
        *BALL,
        "--duration",
        "2",
        "--sample-rate",
        "20000",
        "--json",
        "-",
    ]
    with subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
        proc.stdout.read(10)
        proc.stdout.close()  # the reader goes away, like `| head -c 10`
        err = proc.stderr.read().decode()
        code = proc.wait(timeout=120)
    assert "Traceback" not in err and "BrokenPipe" not in err, err
    assert code == 0  # the reader had what it wanted: no failure


def test_a_plans_racket_pasted_into_simulate_replays_the_hit():
    code, out, _ = run_cli([*PLAN, "--json", "-"])
    assert code == 0
    hit = strict_json(out)["hit"]
    landing = strict_json(out)["landing"]["planned_position"]

    def vec(v):
        return ",".join(repr(float(x)) for x in v)

    code, out, err = run_cli(
        [
            "simulate", *BALL, "--spin", "0,-60,0",
            "--racket-position", vec(hit["racket_position"]),
            "--racket-normal", vec(hit["racket_normal"]),
            "--racket-velocity", vec(hit["racket_velocity"]),
            "--racket-time", repr(hit["time"]),
            "--json", "-",
        ]
    )  # fmt: skip
    assert code == 0, err
    events = strict_json(out)["events"]
    racket = [e for e in events if e["kind"] == "racket"]
    assert len(racket) == 1 and abs(racket[0]["time"] - hit["time"]) < 1e-3
    bounce = [e for e in events if e["kind"] == "table" and e["time"] > hit["time"]][0]
    assert np.linalg.norm(np.subtract(bounce["position"][0:2], landing[0:2])) < 0.005


# -- property-based: random and extreme input never breaks the command ------------------

EXTREMES = [0.0, -0.0, 1e-300, -1e-300, 1e300, -1e300, 1e20, 40.0, 40.0001, 1000.0, 5000.0]
number = st.one_of(
    st.floats(-50, 50, allow_nan=False),
    st.sampled_from(EXTREMES),
    st.sampled_from([math.nan, math.inf, -math.inf]),
)
token = st.one_of(
    st.lists(number, min_size=1, max_size=4).map(lambda v: ",".join(repr(x) for x in v)),
    st.sampled_from(["", ",", "a,b,c", "1,,2", "0x10,0,0", "1e999,0,0", " 1, 2, 3"]),
)
scalar = st.one_of(
    st.floats(0.001, 1.5).map(repr),
    st.floats(0.001, 1.5).map(repr),
    st.floats(0.001, 1.5).map(repr),
    st.sampled_from(["0", "-1", "nan", "inf", "1e9", "x", ""]),
)
PARAM_TEXTS = [
    "",
    "",
    "[ball]\ndrag_coefficient = 0.0\n",
    "[table]\nrestitution = 0.0\n",
    "[table]\nrestitution = 1.5\n",
    "[ball]\nradius = 0.5\n",
    "gravity = 0.0\n",
    "[racket]\nimpulse_coefficient = 1e9\n",
    "[ball\n",
    "[ball]\nmass = 'heavy'\n",
]


def _vector(data, low, high, size=3):
    """Mostly a plausible vector, sometimes anything at all."""
    # (Hypothesis leans towards small draws: the odd branch is the largest value.)
    if data.draw(st.integers(0, 3)) == 3:
        return data.draw(token)
    values = data.draw(st.lists(st.floats(low, high), min_size=size, max_size=size))
    return ",".join(repr(x) for x in values)


def _simulate_args(data, folder):
    position = data.draw(
        st.sampled_from(["1.2,0.1,0.3", "0.5,0,0.02", "1.37,0,0.02", "0.5,0,-0.1", "-1,0,1"])
    )
    if data.draw(st.integers(0, 4)) == 4:
        position = data.draw(token)
    args = ["simulate", "--position", position, "--velocity", _vector(data, -8, 8)]
    if data.draw(st.booleans()):
        args += ["--spin", _vector(data, -300, 300)]
    args += ["--duration", data.draw(scalar)]
    if data.draw(st.booleans()):
        args += ["--sample-rate", data.draw(st.sampled_from(["1000", "50", "1e5", "0", "-3"]))]
    if data.draw(st.booleans()):
        args += ["--racket-position", _vector(data, -2, 0), "--racket-normal", _vector(data, -1, 1)]
        if data.draw(st.booleans()):
            args += ["--racket-velocity", _vector(data, -5, 5)]
    return args


def _plausible_plan_args(data, with_arm):
    """A ball flying at the robot and a target on the opponent's half, in the ranges the
    planner is made for: the request reaches the ball program (and, without --no-arm, the
    arm's program and the closed loop); it may still be unplayable."""

    def vec(*ranges):
        return ",".join(repr(data.draw(st.floats(lo, hi))) for lo, hi in ranges)

    args = [
        "plan",
        "--position", vec((1.0, 1.4), (-0.2, 0.2), (0.25, 0.4)),
        "--velocity", vec((-5.0, -4.0), (-0.3, 0.3), (1.2, 1.8)),
        "--spin", vec((-100.0, 100.0), (-150.0, 150.0), (-100.0, 100.0)),
        "--target", vec((0.3, 1.2), (-0.6, 0.6)),
        "--time", repr(data.draw(st.floats(0.3, 0.7))),
        "--solver", data.draw(st.sampled_from(["snopt", "ipopt"])),
    ]  # fmt: skip
    if with_arm:
        return args
    return [*args, "--no-arm"]


def _paths(data, folder, index):
    args = []
    if data.draw(st.booleans()):
        text = data.draw(st.sampled_from(PARAM_TEXTS))
        path = folder / f"p{index}.toml"
        path.write_text(text)
        choice = data.draw(
            st.sampled_from(
                [str(path), str(folder / "dir"), "/proc/x", "", str(folder / "binary.toml")]
            )
        )
        args += ["--params", choice]
    out = data.draw(st.sampled_from(["json", "json", "json", "dir", "proc", "empty", None]))
    target = {
        "json": str(folder / f"o{index}.json"),
        "dir": str(folder / "dir"),
        "proc": "/proc/o.json",
        "empty": "",
    }.get(out)
    if target is not None:
        args += ["--json", target]
    return args


# How many plausible requests the sweep sends to the ball planner alone and with the arm.
PLAUSIBLE_PLANS = {"ball": 8, "arm": 2}


@pytest.mark.filterwarnings("error::RuntimeWarning")  # a warning is output the user sees
def test_random_input_never_breaks_the_command(folder, capsys):
    tried = {"simulate": 0, "plan": 0, "skipped": 0, "exit": {0: 0, 1: 0, 2: 0}}
    planned = {"ball": {0: 0, 1: 0, 2: 0}, "arm": {0: 0, 1: 0, 2: 0}}
    slowest = [0.0]

    @settings(
        max_examples=int(os.environ.get("DRAKE_TT_CLI_EXAMPLES", "150")),
        deadline=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    )
    @given(data=st.data())
    def check(data):
        index = sum(tried["exit"].values())
        kind = data.draw(st.integers(0, 5))
        if kind == 0:
            with_arm = data.draw(st.integers(0, 3)) == 0
            args = _plausible_plan_args(data, with_arm)
            # Plans that run (seconds with the arm's program and the closed loop, less
            # without) are kept to a few, so that the sweep stays near a minute. (The
            # draws do not depend on it: Hypothesis replays them.)
            where = "arm" if with_arm else "ball"
            if planned[where][0] + planned[where][1] >= PLAUSIBLE_PLANS[where]:
                tried["skipped"] += 1
                return
        elif kind == 1:
            args = [
                "plan",
                "--no-arm",
                "--position",
                data.draw(token),
                "--velocity",
                data.draw(token),
                "--target",
                data.draw(token),
                "--time",
                data.draw(scalar),
            ]
        else:
            args = _simulate_args(data, folder)
        args += _paths(data, folder, index)
        started = time.perf_counter()
        code, out, err = run_cli(args)
        elapsed = time.perf_counter() - started
        slowest[0] = max(slowest[0], elapsed)
        if os.environ.get("DRAKE_TT_SHOW_ERRORS") and elapsed > 2.0:
            print(f"slow ({elapsed:.1f} s): {args}", file=sys.__stderr__)
        assert code in (0, 1, 2), (args, code)
        assert "Traceback" not in err and "Traceback" not in out, (args, err)
        assert elapsed < 60.0, (args, elapsed)
        if code == 2:
            assert len(err.strip().splitlines()) == 1, (args, err)
            if os.environ.get("DRAKE_TT_SHOW_ERRORS"):
                print(err.strip()[:100], file=sys.__stderr__)
        tried["exit"][code] += 1
        tried[args[0]] += 1
        if args[0] == "plan" and "--solver" in args:
            planned["ball" if "--no-arm" in args else "arm"][code] += 1
        for name in os.listdir(folder):
            if name.startswith("o") and name.endswith(".json"):
                strict_json((folder / name).read_text())
                (folder / name).unlink()

    check()
    total = sum(tried["exit"].values())
    with capsys.disabled():
        print(
            f"\n[cli property test] {total} cases: {tried['simulate']} simulate, "
            f"{tried['plan']} plan ({tried['skipped']} more not run); exit 0/1/2: "
            f"{tried['exit'][0]}/{tried['exit'][1]}/"
            f"{tried['exit'][2]}; slowest {slowest[0]:.2f} s; plausible plans exit 0/1/2: "
            f"ball {'/'.join(str(n) for n in planned['ball'].values())}, "
            f"with the arm {'/'.join(str(n) for n in planned['arm'].values())}"
        )
    assert total + tried["skipped"] >= 150
    assert tried["exit"][0] > 0 and tried["exit"][2] > 0
    # The sweep reaches the planner and the arm: plans that ran to an answer, not refusals.
    for where in ("ball", "arm"):
        assert planned[where][0] + planned[where][1] > 0, planned
