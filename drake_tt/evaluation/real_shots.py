"""The real incoming balls shipped in ``data/`` (DeepMind, CC BY 4.0; see its README):
loaded, turned into drake_tt's frame, and sampled reproducibly."""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

SETS = {"rallies": "deepmind_rallies.json", "serves": "deepmind_serves.json"}
CREDIT = (
    'D\'Ambrosio et al., "Achieving Human Level Competitive Robot Table Tennis", '
    "ICRA 2025 (google-deepmind/competitive_robot_table_tennis, CC BY 4.0)"
)


@dataclass(frozen=True)
class Shot:
    id: int
    state: np.ndarray  # [p, v, ω] in drake_tt's world frame (m, m/s, rad/s)


def data_path(name: str) -> Path:
    """The shipped file of the set ``name`` ("rallies" or "serves")."""
    if name not in SETS:
        raise ValueError(f"unknown data set {name!r} (known: {', '.join(SETS)})")
    return Path(str(resources.files("drake_tt.data"))) / SETS[name]


def to_world(record: dict) -> np.ndarray:
    """A record's state in drake_tt's frame: +90° about z from the data's frame."""
    r = record
    return np.array(
        [
            r["pos_y"], -r["pos_x"], r["pos_z"],
            r["vel_y"], -r["vel_x"], r["vel_z"],
            r["w_vel_y"], -r["w_vel_x"], r["w_vel_z"],
        ],
        dtype=float,
    )  # fmt: skip


def load_shots(
    name: str = "rallies",
    count: int | None = None,
    seed: int = 2025,
    path: str | Path | None = None,
) -> list[Shot]:
    """The shots of a set that travel towards the robot, in file order; ``count`` draws a
    seeded sample of that many (kept in file order)."""
    source = Path(path) if path is not None else data_path(name)
    records = json.loads(source.read_text())
    towards = [r for r in records if r["vel_y"] < 0]
    if count is not None:
        rng = np.random.default_rng(seed)
        chosen = rng.choice(len(towards), size=min(count, len(towards)), replace=False)
        towards = [towards[i] for i in sorted(chosen)]
    return [Shot(int(r["id"]), to_world(r)) for r in towards]
