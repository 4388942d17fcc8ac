"""The ``drake-tt`` command line: one module per command in this folder, the options and
number parsing they share in :mod:`drake_tt.app.common`.

Every sub-command reports bad input as one line naming the argument, and exits 2;
``--json PATH`` (or ``-`` for standard output) writes machine-readable results whose
schema the documentation describes. ``-q`` / ``-v`` set the level of drake_tt's loggers
(one per module, on stderr): errors only, or debug messages with timings.
"""

from __future__ import annotations

import argparse
import logging
import sys
import time
from collections.abc import Sequence

from drake_tt.app import (
    common,
    demo_cmd,
    evaluate_cmd,
    fit_cmd,
    plan_cmd,
    play_cmd,
    rally_cmd,
    simulate_cmd,
)
from drake_tt.app.common import UsageError

log = logging.getLogger(__name__)

_LIBRARY_NAMES = (
    "cell",
    "params",
    "scenario",
)  # library parameters that are options of the same name

COMMANDS = {
    "simulate": simulate_cmd,
    "plan": plan_cmd,
    "play": play_cmd,
    "rally": rally_cmd,
    "evaluate": evaluate_cmd,
    "demo": demo_cmd,
    "fit": fit_cmd,
}

LOG_LEVELS = {"error": logging.ERROR, "info": logging.INFO, "debug": logging.DEBUG}


def version_text() -> str:
    from drake_tt.core.versions import versions

    found = versions()
    others = ", ".join(f"{name} {v}" for name, v in found.items() if name != "drake_tt")
    return f"drake_tt {found['drake_tt']} ({others})"


class _Version(argparse.Action):
    """--version: prints drake_tt's version and its libraries' (read when asked)."""

    def __init__(
        self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None
    ):
        super().__init__(option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = common.Parser(
        prog="drake-tt",
        description="Plan and simulate robot table-tennis strokes with Drake.",
    )
    parser.add_argument(
        "--version", action=_Version, help="print the versions of drake_tt, drake, numpy, numba"
    )
    common.add_verbosity(parser, top=True)
    sub = parser.add_subparsers(dest="command", parser_class=common.Parser)
    for module in COMMANDS.values():
        module.add_parser(sub)
    for command in sub.choices.values():
        common.add_verbosity(command)
    return parser


_HANDLER_NAME = "drake-tt command line"


def configure_logging(verbosity: str) -> None:
    """drake_tt's loggers write to the current stderr at the chosen level; Drake's own
    messages are kept to errors with ``-q``."""
    root = logging.getLogger("drake_tt")
    for handler in list(root.handlers):
        if handler.get_name() == _HANDLER_NAME:
            root.removeHandler(handler)
    handler = logging.StreamHandler(sys.stderr)
    handler.set_name(_HANDLER_NAME)
    handler.setFormatter(logging.Formatter("drake-tt: %(levelname)s: %(name)s: %(message)s"))
    root.addHandler(handler)
    root.setLevel(LOG_LEVELS[verbosity])
    root.propagate = False
    if verbosity == "error":
        logging.getLogger("drake").setLevel(logging.ERROR)


def _native_stdout_to_stderr() -> None:
    """From here on, output that native code writes to file 1 (SNOPT's and IPOPT's
    messages, some flushed only at exit) goes to stderr, and ``sys.stdout`` — what this
    program prints, the ``--json -`` document — to the original stdout. Only when
    ``sys.stdout`` is the process's own file 1, and once per process."""
    import os

    try:
        if sys.stdout.fileno() != 1:
            return
    except (AttributeError, OSError, ValueError):
        return  # a captured or replaced stdout (tests, notebooks): leave it alone
    sys.stdout.flush()
    original = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = os.fdopen(original, "w", encoding=sys.stdout.encoding, errors="strict")


def main(argv: Sequence[str] | None = None) -> int:
    from drake_tt.core.params import ParameterError
    from drake_tt.robot.cell import CellError

    started = time.perf_counter()
    argv = common.glue_negative_values(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        _native_stdout_to_stderr()
        try:
            args = parser.parse_args(argv)
        except SystemExit as done:  # --help, --version
            return int(done.code or 0)
        configure_logging(args.verbosity)
        log.debug("parsed the command line in %.3f s", time.perf_counter() - started)
        if args.command is None:
            parser.print_help()
            return 2
        if common.names_stdout(getattr(args, "json", None)):
            # Native output is sent to stderr (above): opening /dev/stdout would follow it.
            args.json = "-"
        for option in ("html", "out", "plot"):
            if common.names_stdout(getattr(args, option, None)):
                raise UsageError(
                    f"--{option}: standard output is only for --json (give '-'); give a file path"
                )
        began = time.perf_counter()
        code = COMMANDS[args.command].run(args)
        sys.stdout.flush()
        log.debug("%s took %.3f s (exit %d)", args.command, time.perf_counter() - began, code)
        return code
    except (UsageError, ParameterError, CellError) as err:
        message = str(err)
        # The library names its parameter (``cell``, ``params``); here it is an option.
        if isinstance(err, (ParameterError, CellError)) and message.startswith(_LIBRARY_NAMES):
            message = "--" + message
        print(f"drake-tt: error: {message}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader of our output went away (`drake-tt ... | head -1`): what it read is
        # all it wanted, so this is no failure. Stop quietly, and keep the interpreter's
        # final flush from failing again.
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
