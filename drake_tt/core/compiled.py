"""How the compiled kernels are loaded: an ahead-of-time extension module when it is built and
current, else numba's just-in-time compiler with its on-disk cache.

A kernel module (:mod:`drake_tt.core.flight_kernels`, :mod:`drake_tt.planning.shooting_kernels`)
is plain Python written in numba's subset. At its end it calls :func:`install`, which puts a
small stand-in in place of each kernel the rest of the package calls; nothing is loaded or
compiled at import time. The first call of any of its kernels loads them all, once:

1. the extension module ``_<name>_aot`` next to the kernel module, built at set-up by
   ``python -m drake_tt.planning.compile_kernels`` (``make setup``), if it exists and was
   built from the sources as they are now (their SHA-256 is recorded next to it). Loading it
   takes milliseconds and does not import numba;
2. otherwise numba's ``njit(cache=True)`` of the same functions. Its cache is written by numba
   next to the source (``__pycache__``), or, where that folder is not writable (a read-only
   install), under the user's cache folder (``~/.cache/numba``), or wherever
   ``NUMBA_CACHE_DIR`` points. Where that cache is missing the compiler runs for tens of
   seconds, and a one-line notice on stderr says so first.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import sys
from collections.abc import Callable, Iterable
from pathlib import Path

# The environment variable that makes the kernels skip the extension module (numba's JIT).
JIT_ONLY_ENV = "DRAKE_TT_JIT_KERNELS"
DIGEST_SUFFIX = ".sources.json"


def sources_digest(paths: Iterable[str | Path]) -> dict[str, str]:
    """The SHA-256 of each source file, by file name."""
    return {Path(p).name: hashlib.sha256(Path(p).read_bytes()).hexdigest() for p in paths}


def digest_path(package_dir: Path, aot_name: str) -> Path:
    return package_dir / f"{aot_name}{DIGEST_SUFFIX}"


def _numpy_abi() -> str:
    import numpy

    return numpy.__version__.split(".")[0]


def record(package_dir: Path, aot_name: str, sources: Iterable[str | Path]) -> Path:
    """Write the digest of ``sources`` that an extension was built from (after building)."""
    path = digest_path(package_dir, aot_name)
    payload = {"sources": sources_digest(sources), "numpy_major": _numpy_abi()}
    path.write_text(json.dumps(payload, indent=2) + "\n")
    return path


def aot_status(package_dir: Path, aot_name: str, sources: Iterable[str | Path]) -> str:
    """ "current", "missing" or "stale": whether the extension matches the sources."""
    path = digest_path(package_dir, aot_name)
    if not any(package_dir.glob(f"{aot_name}.*.so")) and not any(
        package_dir.glob(f"{aot_name}.*.pyd")
    ):
        return "missing"
    try:
        recorded = json.loads(path.read_text())
    except (OSError, ValueError):
        return "stale"
    current = {"sources": sources_digest(sources), "numpy_major": _numpy_abi()}
    return "current" if recorded == current else "stale"


class _Kernel:
    """Stands in for one kernel until the first call, then forwards to the loaded one."""

    def __init__(self, loader: _Loader, name: str, py_func: Callable):
        self._loader, self._name, self.py_func = loader, name, py_func
        self.__doc__ = py_func.__doc__
        self.__name__ = name
        self.__wrapped__ = py_func

    def __call__(self, *args):
        return self._loader.resolve()[self._name](*args)

    def __repr__(self) -> str:
        return f"<compiled kernel {self._loader.module_name}.{self._name}>"


class _Loader:
    def __init__(self, namespace: dict, exported, signatures, jit_only, sources, dependencies):
        self.namespace = namespace
        self.module_name = namespace["__name__"]
        self.package_dir = Path(namespace["__file__"]).resolve().parent
        self.aot_name = "_" + self.module_name.rsplit(".", 1)[1].removesuffix("_kernels") + "_aot"
        self.exported = tuple(exported)
        self.signatures = dict(signatures)
        self.functions = {n: namespace[n] for n in (*jit_only, *exported)}
        self.sources = [Path(namespace["__file__"]).resolve(), *sources]
        self.dependencies = dependencies  # {name: callable giving the dependency's loader}
        self.kind: str | None = None  # "aot" or "jit" once loaded
        self._loaded: dict | None = None

    def resolve(self) -> dict:
        if self._loaded is None:
            loaded = None
            if not os.environ.get(JIT_ONLY_ENV):
                loaded = self._load_aot()
            self._loaded = loaded if loaded is not None else self._load_jit()
            for name in self.exported:
                self.namespace[name] = self._loaded[name]
        return self._loaded

    def _load_aot(self) -> dict | None:
        if aot_status(self.package_dir, self.aot_name, self.sources) != "current":
            return None
        package = self.module_name.rsplit(".", 1)[0]
        try:
            module = importlib.import_module(f"{package}.{self.aot_name}")
        except ImportError:
            return None
        self.kind = "aot"
        return {name: getattr(module, name) for name in self.exported}

    def jit(self) -> dict:
        """numba dispatchers of every function of the module (callees included)."""
        if self.kind == "jit" and self._loaded is not None:
            return self._jit_all
        from numba import njit

        for name, dependency in self.dependencies.items():
            self.namespace[name] = dependency()
        self._jit_all = {n: njit(cache=True)(f) for n, f in self.functions.items()}
        self.namespace.update(self._jit_all)  # callees resolve to dispatchers when compiled
        self.kind = "jit"
        self._loaded = self._jit_all
        return self._jit_all

    def _load_jit(self) -> dict:
        dispatchers = self.jit()
        if not all(_cached(dispatchers[n]) for n in self.exported):
            print(
                f"drake_tt: compiling the {self.aot_name[1:-4]} kernels (numba, "
                "about 30-60 s, once; `make setup` or `python -m "
                "drake_tt.planning.compile_kernels` does it ahead)",
                file=sys.stderr,
                flush=True,
            )
        # Every signature now (from the cache where it is there), so that none compiles
        # later without the notice.
        compile_signatures(dispatchers, self.signatures)
        return dispatchers


def compile_signatures(dispatchers: dict, signatures: dict[str, str]) -> None:
    """Compile (or load from numba's cache) each kernel for its signature's arguments."""
    from numba.core import sigutils

    for name, signature in signatures.items():
        arguments, _ = sigutils.normalize_signature(signature)
        dispatchers[name].compile(arguments)


def _cached(dispatcher) -> bool:
    """Whether numba's on-disk cache holds an entry for this function (any signature)."""
    try:
        return bool(dispatcher._cache._cache_file._load_index())
    except (AttributeError, OSError, ValueError):
        return False


def install(
    namespace: dict,
    exported: Iterable[str],
    signatures: dict[str, str],
    jit_only: Iterable[str] = (),
    sources: Iterable[str | Path] = (),
    dependencies: dict | None = None,
) -> _Loader:
    """Put stand-ins for the ``exported`` kernels of the module whose globals are
    ``namespace`` (``signatures``: each one's, in numba's notation); ``jit_only`` are its
    other functions (callees; compiled into the exported ones). ``sources`` are other
    files compiled into its extension; ``dependencies`` maps a global name to a function
    returning its numba dispatcher (a callee from another kernel module)."""
    loader = _Loader(namespace, exported, signatures, jit_only, sources, dependencies or {})
    for name in loader.exported:
        namespace[name] = _Kernel(loader, name, namespace[name])
    namespace["_LOADER"] = loader
    return loader
