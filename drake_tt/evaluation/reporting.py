"""Small helpers shared by the example scripts and benchmarks: argument parsing,
progress lines with timings, and JSON results."""

from __future__ import annotations

import argparse
import json
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def example_parser(doc: str | None, default_out: str) -> argparse.ArgumentParser:
    """``argparse`` with the examples' shared flags: ``--out DIR`` and ``--quick``."""
    parser = argparse.ArgumentParser(description=doc)
    parser.add_argument("--out", type=Path, default=Path(default_out), help="output folder")
    parser.add_argument("--quick", action="store_true", help="a shorter run (for tests)")
    return parser


@contextmanager
def step(what: str):
    """Prints what is being done and, when it is done, how long it took."""
    print(f"{what} ...", flush=True)
    started = time.perf_counter()
    yield
    print(f"{what}: {time.perf_counter() - started:.2f} s", flush=True)


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Writes an example's result, after its ``schema_version`` and ``software``."""
    from drake_tt.output.serialize import EXAMPLE_SCHEMA_VERSION, stamped

    path.write_text(json.dumps(stamped(EXAMPLE_SCHEMA_VERSION, data), indent=2) + "\n")
    print(f"wrote {path}")
