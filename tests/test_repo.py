"""The repository stands on its own: nothing reads the development workspace, every
design note that code cites is in docs/, and the shipped data carry their licence."""

import re
import subprocess
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def tracked_files():
    listing = subprocess.run(
        ["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    return [ROOT / f for f in listing if (ROOT / f).suffix in {".py", ".md", ".toml", ""}]


def test_nothing_reads_the_workspace_outside_the_repo():
    pattern = re.compile(r"\.\./shared|[\"']shared[\"']\s*/|/ \"shared\"")
    offenders = []
    for path in tracked_files():
        if not path.is_file() or path.name.endswith(".json"):
            continue
        text = path.read_text(errors="ignore")
        if pattern.search(text):
            offenders.append(str(path.relative_to(ROOT)))
    assert offenders == []


def test_cited_design_sections_exist():
    design = (ROOT / "docs" / "design.md").read_text()
    sections = set(re.findall(r"^## (\d+)\.", design, flags=re.MULTILINE))
    cited = set()
    for path in tracked_files():
        if path.is_file():
            cited |= set(re.findall(r"design\.md`? §(\d+)", path.read_text(errors="ignore")))
    assert cited and cited <= sections, cited - sections
    assert (ROOT / "docs" / "references.md").is_file()


def test_shipped_shots_load_in_our_frame_with_their_credit():
    from drake_tt.evaluation.real_shots import CREDIT, load_shots

    readme = (ROOT / "data" / "README.md").read_text()
    assert "CC BY 4.0" in readme and "D'Ambrosio" in readme and "D'Ambrosio" in CREDIT
    shots = load_shots("rallies", count=50, seed=1)
    assert len(shots) == 50 and len({s.id for s in shots}) == 50
    states = np.array([s.state for s in shots])
    assert np.all(states[:, 3] < 0)  # towards the robot, along -x in our frame
    assert np.all(np.abs(states[:, 0]) < 3.0) and np.all(states[:, 2] > 0)
    assert len(load_shots("serves")) == 2704


def test_the_ball_program_solves_with_one_blas_thread(monkeypatch):
    """The README's timings assume it (BLAS threads made the report formulation 6-8x
    slower on 2 cores)."""
    from threadpoolctl import threadpool_info

    from drake_tt.core.params import Params
    from drake_tt.evaluation.scenarios import TOPSPIN
    from drake_tt.planning import ball_program

    seen = []
    original = ball_program.predict_incoming

    def spy(*args, **kwargs):
        seen.extend(i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas")
        return original(*args, **kwargs)

    monkeypatch.setattr(ball_program, "predict_incoming", spy)
    ball_program.plan_ball(TOPSPIN.request(), Params())
    assert seen and set(seen) == {1}
