"""Compile the package's numba kernels once, ahead of time: ``python -m
drake_tt.planning.compile_kernels`` (``make setup`` runs it).

Each kernel module (:mod:`drake_tt.core.flight_kernels`, :mod:`drake_tt.robot.reach`,
:mod:`drake_tt.planning.shooting_kernels`) becomes an extension module next to it
(numba's ahead-of-time compiler; it needs setuptools and a C compiler), with the SHA-256 of
its sources recorded beside it, so that a process loads it in milliseconds without
importing numba (:mod:`drake_tt.core.compiled`). Where that cannot be built, the same
kernels are compiled by numba's JIT into its disk cache instead, for the same signatures.

``--check`` reports whether every module is current and compiles nothing (exit 1 if not).
"""

from __future__ import annotations

import argparse
import importlib
import sys
import time
import warnings
from pathlib import Path

MODULES = (  # in build order: a module's callees first
    "drake_tt.core.flight_kernels",
    "drake_tt.robot.reach",
    "drake_tt.planning.shooting_kernels",
)
# About how long each takes to build (its CPU seconds measured with `time`, rounded up).
EXPECTED_S = {
    "drake_tt.core.flight_kernels": 15,
    "drake_tt.robot.reach": 10,
    "drake_tt.planning.shooting_kernels": 30,
}


def signatures(module) -> dict[str, str]:
    """Each exported kernel's signature (numba's notation)."""
    return module.SIGNATURES


def _sources(module) -> list[Path]:
    loader = getattr(module, "_LOADER", None)
    return loader.sources if loader is not None else [Path(module.__file__).resolve()]


def _aot_name(module) -> str:
    return "_" + module.__name__.rsplit(".", 1)[1].removesuffix("_kernels") + "_aot"


def _dispatchers(module) -> dict:
    loader = getattr(module, "_LOADER", None)
    if loader is not None:
        return loader.jit()
    return {n: getattr(module, n) for n in signatures(module)}


def status(name: str) -> str:
    from drake_tt.core import compiled

    module = importlib.import_module(name)
    here = Path(module.__file__).resolve().parent
    return compiled.aot_status(here, _aot_name(module), _sources(module))


def build_aot(name: str) -> Path:
    """The extension module of one kernel module (raises where it cannot be built)."""
    from drake_tt.core import compiled

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # numba.pycc's pending-deprecation notice
        from numba.pycc import CC
    module = importlib.import_module(name)
    dispatchers = _dispatchers(module)  # binds the callees to numba dispatchers
    here = Path(module.__file__).resolve().parent
    cc = CC(_aot_name(module))
    cc.output_dir = str(here)
    cc.verbose = False
    for kernel, signature in signatures(module).items():
        cc.export(kernel, signature)(dispatchers[kernel].py_func)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cc.compile()
    return compiled.record(here, _aot_name(module), _sources(module))


def build_jit(name: str) -> None:
    """numba's JIT cache of one kernel module, for the signatures above."""
    from drake_tt.core import compiled

    module = importlib.import_module(name)
    compiled.compile_signatures(_dispatchers(module), signatures(module))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m drake_tt.planning.compile_kernels", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--check", action="store_true", help="report only; exit 1 if stale")
    parser.add_argument(
        "--jit", action="store_true", help="fill numba's JIT cache instead of building"
    )
    args = parser.parse_args(argv)
    if args.check:
        states = {name: status(name) for name in MODULES}
        for name, state in states.items():
            print(f"{name}: {state}")
        return 0 if all(s == "current" for s in states.values()) else 1
    total = time.perf_counter()
    for name in MODULES:
        if not args.jit and status(name) == "current":
            print(f"{name}: compiled already", flush=True)
            continue
        short = name.rsplit(".", 1)[1].removesuffix("_kernels")
        print(
            f"compiling the {short} kernels (about {EXPECTED_S[name]} s, once) ...",
            end=" ",
            flush=True,
        )
        started, cpu = time.perf_counter(), time.process_time()
        how = "extension module"
        if args.jit:
            build_jit(name)
            how = "numba cache"
        else:
            try:
                build_aot(name)
            except Exception as error:  # no C compiler or setuptools: numba's cache instead
                print(f"\n  (no extension module: {error}; numba's cache instead)", end=" ")
                build_jit(name)
                how = "numba cache"
        print(
            f"done in {time.perf_counter() - started:.0f} s ({how}; "
            f"{time.process_time() - cpu:.0f} s of CPU)",
            flush=True,
        )
    print(f"kernels ready ({time.perf_counter() - total:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
