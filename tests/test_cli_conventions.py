"""What users of a command line expect: --version, -q / -v through logging, every option's
default in its help, --json /dev/stdout as '-', a closed pipe that is no error."""

import argparse
import contextlib
import io
import json
import logging
import subprocess
import sys
from importlib.metadata import version

import pytest

from drake_tt.app import common
from drake_tt.app.cli import build_parser, configure_logging, main

SIMULATE = ["simulate", "--position", "1.2,0.1,0.3", "--velocity", "-4.5,0,1.5",
            "--duration", "1.0"]  # fmt: skip


def run_cli(args):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(args)
    return code, out.getvalue(), err.getvalue()


def _process(args, **kwargs):
    return subprocess.run(
        [sys.executable, "-m", "drake_tt", *args],
        capture_output=True,
        text=True,
        timeout=120,
        **kwargs,
    )


def test_version_names_drake_tt_and_its_libraries():
    result = _process(["--version"])
    assert result.returncode == 0 and result.stderr == "", result.stderr
    line = result.stdout.strip()
    assert len(line.splitlines()) == 1
    for name in ("drake_tt", "drake", "numpy", "numba"):
        assert f"{name} {version(name)}" in line, line


@pytest.mark.parametrize("path", ["/dev/stdout", "/dev/fd/1", "/proc/self/fd/1"])
def test_json_to_the_stdout_device_is_standard_output(tmp_path, path):
    target = tmp_path / "run.json"
    with target.open("w") as f:
        result = subprocess.run(
            [sys.executable, "-m", "drake_tt", *SIMULATE, "--json", path],
            stdout=f,
            stderr=subprocess.PIPE,
            text=True,
            timeout=120,
        )
    assert result.returncode == 0, result.stderr
    data = json.loads(target.read_text())  # exactly one document, nothing else
    assert data["events"][0]["kind"] == "table"
    assert "{" not in result.stderr


def test_an_empty_params_value_is_called_empty():
    code, _, err = run_cli([*SIMULATE, "--params", ""])
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1, err
    assert "--params: the value is empty" in lines[0] and "directory" not in lines[0]


def _module_messages(verbosity):
    """What a drake_tt module's logger shows at each level under ``verbosity``."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        configure_logging(verbosity)
        logger = logging.getLogger("drake_tt.some.module")
        logger.debug("a debug message")
        logger.info("an info message")
        logger.error("an error message")
    configure_logging("info")
    return err.getvalue()


def test_quiet_shows_errors_only_and_verbose_shows_debug():
    assert _module_messages("error").splitlines() == [
        "drake-tt: ERROR: drake_tt.some.module: an error message"
    ]
    assert len(_module_messages("info").splitlines()) == 2
    assert len(_module_messages("debug").splitlines()) == 3


@pytest.mark.parametrize("where", ["before", "after"])
def test_verbose_logs_timings_and_quiet_logs_nothing(where):
    def args(flag):
        return [flag, *SIMULATE] if where == "before" else [*SIMULATE, flag]

    code, out, err = run_cli(args("-v"))
    assert code == 0 and "simulated" in out
    debug = [line for line in err.splitlines() if line.startswith("drake-tt: DEBUG: ")]
    assert any("simulate took" in line for line in debug), err
    code, out, err = run_cli(args("-q"))
    assert code == 0 and "simulated" in out and err == "", err
    code, _, err = run_cli([*SIMULATE, "-q", "-v"])
    assert code == 2 and "not allowed with" in err


def _commands():
    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return parser, sub.choices


def _sub_commands(parser):
    """Every parser under ``parser`` (fit's ``flight`` and ``racket`` too)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                yield name, child
                yield from ((f"{name} {n}", c) for n, c in _sub_commands(child))


def test_every_option_with_a_default_shows_it_once():
    parser, _ = _commands()
    checked = 0
    for name, command in _sub_commands(parser):
        formatter = command._get_formatter()
        for action in command._actions:
            default = action.default
            if (
                not action.option_strings
                or action.required
                or default is None
                or default is argparse.SUPPRESS
                or isinstance(default, bool)
            ):
                continue
            text = formatter._expand_help(action)
            assert text.lower().count("default") >= 1, (name, action.option_strings, text)
            assert text.count("(default ") <= 1, (name, action.option_strings, text)
            checked += 1
    assert checked >= 25


def test_defaults_are_written_as_typed():
    parser, commands = _commands()
    help_text = " ".join(commands["simulate"].format_help().split())
    assert "(default 0,0,0; at most" in help_text  # the spin's own text, not repeated
    assert "(default 1000)" in help_text  # --sample-rate
    assert common.format_default(2.0) == "2"


@pytest.mark.parametrize("command", ["plan", "demo"])
def test_the_solver_option_says_what_each_solver_is(command):
    _, commands = _commands()
    text = " ".join(commands[command].format_help().split())
    assert "snopt = SNOPT" in text and "ipopt = IPOPT" in text and "(default snopt)" in text
