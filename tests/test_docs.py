"""The front page and the documentation site as a user meets them: the README is short
and its Python snippet runs as shown; the MkDocs site builds with --strict; the pages speak
of the project only."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
PAGES = sorted((ROOT / "docs").glob("*.md"))
# What a user reads besides the pages: the shipped presets' and data folders' texts.
SHIPPED_TEXTS = sorted((ROOT / "drake_tt" / "core" / "presets").glob("*.toml")) + sorted(
    (ROOT / "data").rglob("README.md")
)


def python_blocks(text: str) -> list[str]:
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def output_block_after(text: str, code: str) -> str:
    """The ``` block that follows a code block (its printed output)."""
    after = text[text.index(code) + len(code) :]
    after = after[after.index("```") + 3 :]  # past the code block's own closing fence
    found = re.search(r"```\n(.*?)```", after, flags=re.S)
    assert found, "no output block after the snippet"
    return found.group(1)


def test_the_readme_is_a_short_front_page():
    assert len(README.splitlines()) <= 200
    for heading in ("## Install and run", "## From Python", "## Status", "## Documentation"):
        assert heading in README
    assert "make demo" in README and "make test" in README and "pip install -e ." in README


@pytest.mark.parametrize("path", [ROOT / "README.md", *PAGES, *SHIPPED_TEXTS], ids=lambda p: p.name)
def test_user_docs_speak_of_the_project_only(path):
    text = path.read_text()
    assert not re.search(r"\bissues? ?#?\d+", text, flags=re.I), "an issue number"
    for note in ("this machine was", "that hour", "that day", "session"):
        assert note not in text.lower(), note


def test_the_readme_snippet_runs_and_prints_what_the_readme_shows(tmp_path):
    (snippet,) = python_blocks(README)
    shown = output_block_after(README, snippet)
    run = subprocess.run(
        [sys.executable, "-c", snippet], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == shown.split()


def test_the_python_page_runs(tmp_path):
    (code,) = python_blocks((ROOT / "docs" / "python.md").read_text())
    run = subprocess.run(
        [sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600
    )
    assert run.returncode == 0, run.stderr


def test_the_site_builds_strictly(tmp_path):
    run = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
        env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"},
    )  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    assert (tmp_path / "api" / "index.html").read_text().count("doc-function") > 20
