"""What the ``drake-tt`` commands share: the one-line usage error, the argument
parser that raises it, number and vector parsing, the options several commands take, and
writing results."""

from __future__ import annotations

import argparse
import math
import re
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from drake_tt.core.params import MAX_DISTANCE

__all__ = ["MAX_DISTANCE"]  # the commands import it from here


class UsageError(Exception):
    """Bad command-line input; the message is one line naming the argument."""


# What --solver chooses (plan, demo): the solver of the ball's program. The arm's program
# is always solved with SNOPT.
SOLVER_HELP = (
    "solver of the ball's program: snopt = SNOPT (sequential quadratic programming, "
    "shipped with Drake's binary packages), ipopt = IPOPT (interior point, with a "
    "limited-memory Hessian approximation)"
)


def format_default(value: Any) -> str:
    """A default as a user would type it: ``0,0,0`` for a vector, ``2`` for 2.0."""
    if isinstance(value, np.ndarray):
        return ",".join(f"{x:g}" for x in value.ravel())
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


class DefaultsFormatter(argparse.HelpFormatter):
    """Every option's help ends with its default, unless the help already names it (or
    there is none to name: a required option, a flag, no default)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if (
            not action.option_strings
            or action.required
            or default is None
            or default is argparse.SUPPRESS
            or isinstance(default, bool)
            or "default" in text.lower()
        ):
            return text
        return f"{text} (default {format_default(default).replace('%', '%%')})"


class Parser(argparse.ArgumentParser):
    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", DefaultsFormatter)
        super().__init__(*args, **kwargs)

    def add_argument(self, *args: Any, **kwargs: Any) -> argparse.Action:
        if "--solver" in args and not kwargs.get("help"):
            kwargs["help"] = SOLVER_HELP
        return super().add_argument(*args, **kwargs)

    def error(self, message: str) -> None:  # one line, no usage dump
        raise UsageError(message)


def add_verbosity(parser: argparse.ArgumentParser, top: bool = False) -> None:
    """-q / -v: the log level of drake_tt's loggers (errors only / debug, with timings)."""
    group = parser.add_mutually_exclusive_group()
    default = "info" if top else argparse.SUPPRESS
    group.add_argument(
        "-q",
        "--quiet",
        dest="verbosity",
        action="store_const",
        const="error",
        default=default,
        help="log errors only",
    )
    group.add_argument(
        "-v",
        "--verbose",
        dest="verbosity",
        action="store_const",
        const="debug",
        default=default,
        help="log debug messages too (what each step did and how long it took)",
    )


# The paths that name the process's standard output: --json treats them as '-'.
STDOUT_PATHS = frozenset({"/dev/stdout", "/dev/fd/1", "/proc/self/fd/1"})


def names_stdout(path: str | None) -> bool:
    """Whether ``path`` names the process's standard output: one of :data:`STDOUT_PATHS`
    however spelt (``/dev//stdout``, ``/dev/./stdout``), or a link to one."""
    import os

    if not path or path == "-":
        return False
    p = os.path.normpath(path)
    for _ in range(10):  # links to links, but no loop
        if p in STDOUT_PATHS or p == f"/proc/{os.getpid()}/fd/1":
            return True
        if not os.path.islink(p):
            return False
        p = os.path.normpath(os.path.join(os.path.dirname(p), os.readlink(p)))
    return False


def vector(length: int, max_norm: float | None = None, quantity: str = "", unit: str = ""):
    def parse(text: str) -> np.ndarray:
        parts = text.split(",")
        if len(parts) != length:
            raise argparse.ArgumentTypeError(
                f"needs {length} comma-separated numbers, got {text!r}"
            )
        try:
            values = np.array([float(part) for part in parts])
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a list of numbers") from None
        if not np.all(np.isfinite(values)):
            raise argparse.ArgumentTypeError(f"{text!r} must be finite numbers (no NaN or inf)")
        if max_norm is not None:
            from drake_tt.sim.simulator import check_magnitude

            try:
                check_magnitude(values, max_norm, quantity, unit)
            except ValueError as err:
                raise argparse.ArgumentTypeError(str(err)) from None
        return values

    return parse


def number(upper: float, zero_allowed: bool = False):
    """A finite number in (0, upper], or [0, upper] with ``zero_allowed``."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
        low_ok = value >= 0.0 if zero_allowed else value > 0.0
        if not (math.isfinite(value) and low_ok and value <= upper):
            bracket = "[" if zero_allowed else "("
            raise argparse.ArgumentTypeError(f"must be in {bracket}0, {upper}], got {text}")
        return value

    return parse


# A value such as "-4,0,3" would be taken for an option; glue it to its flag instead.
NEGATIVE_VALUE = re.compile(r"^-[\d.]")


def glue_negative_values(argv: Sequence[str]) -> list[str]:
    out: list[str] = []
    for token in argv:
        if out and out[-1].startswith("--") and "=" not in out[-1] and NEGATIVE_VALUE.match(token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def add_cell(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--cell",
        metavar="NAME|FILE",
        default=None,
        help="robot cell: a shipped cell's name (default kr6) or a cell YAML file",
    )


def add_params(parser: argparse.ArgumentParser) -> None:
    from drake_tt.core.params import presets

    parser.add_argument(
        "--params",
        metavar="FILE|PRESET",
        help=f"TOML file of physical parameters, or a preset: {', '.join(presets())} "
        "(default: the built-in values, docs/models.md)",
    )


def add_common(parser: argparse.ArgumentParser) -> None:
    add_cell(parser)
    add_params(parser)
    add_outputs(parser)


def add_outputs(parser: argparse.ArgumentParser) -> None:
    """--json, --html and --meshcat."""
    parser.add_argument(
        "--json", metavar="PATH", help="write results as JSON to PATH ('-' for stdout)"
    )
    parser.add_argument(
        "--html", metavar="PATH", help="write a self-contained Meshcat HTML replay to PATH"
    )
    parser.add_argument(
        "--meshcat",
        action="store_true",
        help="show the replay live in Meshcat and keep serving it until Ctrl-C",
    )


BROWSER_WAIT_S = 10.0  # s a live view waits for a browser before the run starts


def wait_for_browser(meshcat, what: str) -> None:
    """Prints Meshcat's address (on stderr) and waits up to :data:`BROWSER_WAIT_S` for a
    browser to connect, so that a live run is seen from its start."""
    import time

    print(f"Meshcat: {meshcat.web_url()}  ({what})", file=sys.stderr, flush=True)
    if meshcat.GetNumActiveConnections() == 0:
        print(f"waiting up to {BROWSER_WAIT_S:g} s for a browser ...", file=sys.stderr, flush=True)
        deadline = time.monotonic() + BROWSER_WAIT_S
        while meshcat.GetNumActiveConnections() == 0 and time.monotonic() < deadline:
            time.sleep(0.1)


def serve_until_interrupted(meshcat, replay: str = "the replay plays in slow motion") -> None:
    """Keeps the Meshcat server up until Ctrl-C; its address goes to stderr, so that a
    ``--json -`` document on stdout stays alone there."""
    import time

    print(f"Meshcat: {meshcat.web_url()}  ({replay}; Ctrl-C to quit)", file=sys.stderr, flush=True)
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass


KERNEL_FOLDERS = ("/proc", "/sys")


def check_writable(path: str | None, flag: str) -> None:
    """Fails with one line unless ``path`` can be written (tested by creating it)."""
    import os

    if path is None or (path == "-" and flag == "--json"):
        return
    if path == "":
        hint = " (use '-' for standard output)" if flag == "--json" else ""
        raise UsageError(f"{flag}: the path is empty{hint}")
    if path == "-":
        raise UsageError(f"{flag}: '-' is not supported here; give a file path")
    full = os.path.realpath(path)
    if any(full == d or full.startswith(d + "/") for d in KERNEL_FOLDERS):
        raise UsageError(f"{flag}: {path!r} is in a kernel interface folder, not a file")
    if os.path.isdir(full):
        raise UsageError(f"{flag}: {path!r} is a directory; give a file path")
    folder = os.path.dirname(full)
    if not os.path.isdir(folder):
        raise UsageError(f"{flag}: folder {folder!r} does not exist")
    if os.path.exists(full):
        if not os.path.isfile(full) and full != os.devnull:
            raise UsageError(f"{flag}: {path!r} is not a regular file")
        if not os.access(full, os.W_OK):
            raise UsageError(f"{flag}: {path!r} is not writable")
        return
    try:
        os.close(os.open(full, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644))
    except OSError as err:
        raise UsageError(f"{flag}: cannot create {path!r}: {err.strerror}") from None
    os.unlink(full)


def check_outputs(args: argparse.Namespace) -> None:
    check_writable(getattr(args, "json", None), "--json")
    check_writable(getattr(args, "html", None), "--html")


def checked_ball_state(args: argparse.Namespace, params) -> np.ndarray:
    """The ball state of --position/--velocity/--spin, checked against the scene, and the
    output paths checked writable — before any work is done."""
    from drake_tt.sim.simulator import validate_initial_state

    state = np.concatenate([args.position, args.velocity, args.spin])
    try:
        validate_initial_state(state, params)
    except ValueError as err:
        raise UsageError(f"--position: {err}") from None
    return state


def add_ball_state(parser: argparse.ArgumentParser) -> None:
    from drake_tt.core.params import MAX_BALL_SPEED, MAX_SPIN

    parser.add_argument(
        "--position",
        required=True,
        type=vector(3, MAX_DISTANCE, "distance from the table's centre", "m"),
        metavar="X,Y,Z",
        help=f"ball centre, m (within {MAX_DISTANCE:g} m of the table's centre)",
    )
    parser.add_argument(
        "--velocity",
        required=True,
        type=vector(3, MAX_BALL_SPEED, "ball speed", "m/s"),
        metavar="VX,VY,VZ",
        help=f"ball velocity, m/s (speed at most {MAX_BALL_SPEED:g})",
    )
    parser.add_argument(
        "--spin",
        type=vector(3, MAX_SPIN, "spin", "rad/s"),
        default=np.zeros(3),
        metavar="WX,WY,WZ",
        help=f"angular velocity in rad/s (default 0,0,0; at most {MAX_SPIN:g} rad/s)",
    )


def add_goal(parser: argparse.ArgumentParser, auto: bool = False) -> None:
    """--target and --time; with ``auto`` also ``--target auto`` (the planner chooses the
    target, and the flight time unless --time is given), --opponent and --target-weight."""
    parse = vector(2)

    def target(text: str):
        return AUTO if auto and text == AUTO else parse(text)

    parser.add_argument(
        "--target",
        required=True,
        type=target,
        metavar="X,Y" + ("|auto" if auto else ""),
        help="landing point on the opponent's half (x > 0), m"
        + (
            "; 'auto': the planner chooses it and the flight time, for the most probable "
            "legal return that is hard to reach (docs/robust.md)"
            if auto
            else ""
        ),
    )
    parser.add_argument(
        "--time",
        required=not auto,
        default=None,
        type=number(5.0),
        metavar="T",
        help="flight time from the hit to the landing, s"
        + ("; with --target auto, optional (chosen when not given)" if auto else ""),
    )
    if auto:
        parser.add_argument(
            "--opponent",
            type=vector(2, MAX_DISTANCE, "distance from the table's centre", "m"),
            default=None,
            metavar="X,Y",
            help="with --target auto: where the opponent stands, m (default 0.5 m behind "
            "the middle of the far end line)",
        )
        parser.add_argument(
            "--target-weight",
            type=float,
            default=None,
            metavar="W",
            help="with --target auto: the weight of difficulty against safety, in [0, 1] "
            "(0: the safest return, 1: the hardest safe one; default 0.5)",
        )


AUTO = "auto"


def goal(args: argparse.Namespace, params, grid: dict | None = None):
    """(target or None, flight time or None, TargetOptions) of --target/--time/--opponent/
    --target-weight, checked: a target on the opponent's half, --time unless auto, the
    auto options only with auto; ``grid``: the chooser's candidates (default its own)."""
    from drake_tt.planning.target_types import TargetOptions

    auto = isinstance(args.target, str)
    opponent, weight = getattr(args, "opponent", None), getattr(args, "target_weight", None)
    if not auto:
        check_target(args.target, params)
        if args.time is None:
            raise UsageError("--time: required with a given --target")
        for flag, value in (("--opponent", opponent), ("--target-weight", weight)):
            if value is not None:
                raise UsageError(f"{flag}: only with --target auto")
        return args.target, args.time, TargetOptions()
    if weight is not None and not (math.isfinite(weight) and 0.0 <= weight <= 1.0):
        raise UsageError(f"--target-weight {weight:g} is outside [0, 1]")
    try:
        options = TargetOptions(
            opponent=None if opponent is None else tuple(float(v) for v in opponent),
            weight=0.5 if weight is None else weight,
            **(grid or {}),
        )
    except ValueError as err:  # the opponent's range
        raise UsageError(f"--opponent: {err}") from None
    return None, args.time, options


def add_robust(parser: argparse.ArgumentParser) -> None:
    """--robust / --no-robust and --confidence: the return kept legal under the measured
    errors (docs/robust.md), on by default."""
    parser.add_argument(
        "--robust",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="keep the return legal under the measured racket and table errors: the net "
        "clearance and the distance to the lines get margins of their spread (default on, "
        "with the shooting formulation; --no-robust plans for the model exactly)",
    )
    parser.add_argument(
        "--confidence",
        type=float,
        default=None,
        metavar="P",
        help="the probability of a legal return the robust margins are set for, in "
        "[0.5, 0.9995] (default 0.995; estimated on 20,000 samples)",
    )


# The highest confidence asked for: P(legal) is estimated on 20,000 samples (1/20,000 =
# 0.00005 a sample), so a margin for more cannot be told from one for less.
MAX_CONFIDENCE = 0.9995


def robust_options(args: argparse.Namespace, supported: bool = True):
    """The RobustOptions of --robust/--confidence: None with --no-robust, or by default
    where not ``supported`` (the report formulation); an explicit --robust there fails."""
    from drake_tt.planning.robust_types import RobustOptions

    confidence = args.confidence
    if args.robust and not supported:
        raise UsageError(
            "--robust: the robust margins need the shooting formulation (--formulation shooting)"
        )
    robust = supported if args.robust is None else args.robust
    if confidence is not None and not robust:
        raise UsageError("--confidence: only with --robust (it sets the robust margins)")
    if not robust:
        return None
    if confidence is None:
        return RobustOptions()
    if not (math.isfinite(confidence) and 0.5 <= confidence <= MAX_CONFIDENCE):
        raise UsageError(f"--confidence {confidence:g} is outside [0.5, {MAX_CONFIDENCE:g}]")
    return RobustOptions(confidence=confidence)


def print_robust(plan) -> None:
    """One line of a plan's robust report (nothing for a nominal plan)."""
    r = getattr(plan, "robust", None)
    if r is None:
        return
    held = "the margins hold" if r.margins_met else f"MARGINS SHORT: {r.message}"
    print(
        f"  robust: P(legal) {r.probability_legal:.4f} (asked {r.confidence:g}); net "
        f"clearance {r.net_clearance_m * 100:.1f} cm (σ {r.net_std_m * 100:.1f}), nearest "
        f"line {r.edge_distance_m * 100:.1f} cm (σ x {r.landing_std_m[0] * 100:.1f}, y "
        f"{r.landing_std_m[1] * 100:.1f}); {held}"
    )


def print_choice(choice) -> None:
    """One line of how the planner chose its target (nothing when it was given)."""
    if choice is None:
        return
    if choice.target is None:
        print(f"target auto: {choice.message}")
        return
    x, y = choice.target
    print(
        f"target auto: ({x:g}, {y:g}) m in {choice.flight_time:g} s; P(legal) "
        f"{choice.probability_legal:.4f}, difficulty {choice.difficulty:.2f} (weight "
        f"{choice.weight:g}, opponent at {np.round(choice.opponent, 2).tolist()} m; "
        f"{len(choice.candidates)} candidates, {choice.wall_time_s * 1e3:.0f} ms)"
        + ("" if choice.safe else f"; NOT SAFE: {choice.message}")
    )


def write_json(destination: str, payload: dict[str, Any]) -> None:
    from drake_tt.output.serialize import dumps

    text = dumps(payload)
    if destination == "-":
        sys.stdout.write(text + "\n")
    else:
        with open(destination, "w") as f:
            f.write(text + "\n")


def check_target(target: np.ndarray, params) -> None:
    """The target must be a point of the opponent's half (the one check of
    :func:`drake_tt.core.geometry.check_target`), mapped to ``--target``."""
    from drake_tt.core.geometry import check_target as check

    try:
        check(target, params.geometry)
    except ValueError as err:
        message = str(err)
        raise UsageError(f"--target: {message.removeprefix('target ')}") from None


def write_text(destination: str, text: str) -> None:
    try:
        with open(destination, "w") as f:
            f.write(text)
    except OSError as err:
        raise UsageError(f"--out: cannot write {destination!r}: {err.strerror}") from None
