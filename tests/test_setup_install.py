"""Set-up: the constraints file pins what pyproject.toml allows, make's demo installs only the
package, the test target the test extras, and benchmark results say what produced them."""

import re
import sys
from pathlib import Path

from packaging.requirements import Requirement

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parent.parent


def _pins() -> dict[str, str]:
    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            name, _, version = line.partition("==")
            assert version, f"not an exact pin: {line}"
            pins[name.lower().replace("_", "-")] = version
    return pins


def _requirements() -> list[Requirement]:
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    found = [Requirement(r) for r in project["dependencies"]]
    found += [Requirement(r) for r in project["optional-dependencies"]["test"]]
    return found


def test_the_constraints_pin_every_dependency_within_its_range():
    pins = _pins()
    assert "drake-tt" not in pins and "drake_tt" not in pins
    for requirement in _requirements():
        if requirement.marker is not None and not requirement.marker.evaluate():
            continue
        name = requirement.name.lower().replace("_", "-")
        assert name in pins, f"{name} is not pinned in constraints.txt"
        assert requirement.specifier.contains(pins[name], prereleases=True), (
            f"{name}=={pins[name]} is outside {requirement.specifier}"
        )


def _recipe(makefile: str, target: str) -> str:
    match = re.search(rf"^{re.escape(target)}\s*:[^\n]*\n((?:\t[^\n]*\n)*)", makefile, re.M)
    assert match, f"no target {target}"
    return match.group(0)


def test_the_demo_installs_the_package_only_and_the_tests_their_extras():
    makefile = (ROOT / "Makefile").read_text()
    package = _recipe(makefile, "$(BIN)/drake-tt")
    assert "[test]" not in package and "-e ." in package
    extras = _recipe(makefile, "$(VENV)/.test-extras")
    assert "-e '.[test]'" in extras
    assert "$(VENV)/.test-extras" not in _recipe(makefile, "demo")
    assert "$(VENV)/.test-extras" in _recipe(makefile, "test")
    assert "-c constraints.txt" in makefile.split("PIP_INSTALL =", 1)[1].split("\n", 1)[0]
    assert "$(PIP_INSTALL)" in package and "$(PIP_INSTALL)" in extras
    # set-up compiles the kernels, so that no later command waits for the compiler
    assert "drake_tt.planning.compile_kernels" in makefile
    assert "$(KERNELS)" in _recipe(makefile, "setup")


def test_every_benchmark_result_records_its_schema_and_versions():
    from benchmarks.common import SCHEMA_VERSION, stamp

    out = stamp()
    assert out["schema_version"] == SCHEMA_VERSION
    assert set(out["versions"]) == {"drake_tt", "drake", "numpy", "numba"}
    import numpy

    assert out["versions"]["numpy"] == numpy.__version__
    assert all(out["versions"].values())
