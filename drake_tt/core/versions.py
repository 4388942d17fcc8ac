"""The versions of drake_tt and of the libraries its results depend on, as installed."""

from __future__ import annotations

# The distributions whose versions a result records, by the name they are installed as.
DISTRIBUTIONS = ("drake_tt", "drake", "numpy", "numba")


def installed_version(distribution: str) -> str:
    """The installed version of ``distribution`` (from its metadata, nothing imported);
    ``"unknown"`` when it is not installed (e.g. drake_tt run from a source tree)."""
    from importlib.metadata import PackageNotFoundError, version  # ~40 ms: when asked

    try:
        return version(distribution)
    except PackageNotFoundError:
        return "unknown"


def versions() -> dict[str, str]:
    """``{"drake_tt": ..., "drake": ..., "numpy": ..., "numba": ...}``."""
    return {name: installed_version(name) for name in DISTRIBUTIONS}


def __getattr__(name: str):
    if name == "__version__":  # read from the metadata on first use
        return installed_version("drake_tt")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
