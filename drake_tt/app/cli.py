"""The ``drake-tt`` command line: one module per command in this folder, the options and
number parsing they share in :mod:`drake_tt.app.common`.

Every sub-command reports bad input as one line naming the argument, and exits 2;
``--json PATH`` (or ``-`` for standard output) writes machine-readable results whose
schema the documentation describes.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from drake_tt.app import (
    common,
    demo_cmd,
    evaluate_cmd,
    fit_cmd,
    plan_cmd,
    play_cmd,
    simulate_cmd,
)
from drake_tt.app.common import UsageError

COMMANDS = {
    "simulate": simulate_cmd,
    "plan": plan_cmd,
    "play": play_cmd,
    "evaluate": evaluate_cmd,
    "demo": demo_cmd,
    "fit": fit_cmd,
}


def build_parser() -> argparse.ArgumentParser:
    parser = common.Parser(
        prog="drake-tt",
        description="Plan and simulate robot table-tennis strokes with Drake.",
    )
    sub = parser.add_subparsers(dest="command", parser_class=common.Parser)
    for module in COMMANDS.values():
        module.add_parser(sub)
    return parser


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

    argv = common.glue_negative_values(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        _native_stdout_to_stderr()
        args = parser.parse_args(argv)
        if args.command is None:
            parser.print_help()
            return 2
        code = COMMANDS[args.command].run(args)
        sys.stdout.flush()
        return code
    except (UsageError, ParameterError, CellError) as err:
        print(f"drake-tt: error: {err}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader of our output went away (`drake-tt ... | head -1`): stop quietly.
        import os

        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
