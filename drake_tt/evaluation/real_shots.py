"""The real incoming balls shipped in ``data/`` (DeepMind, CC BY 4.0; see its README):
loaded, checked, turned into drake_tt's frame, and sampled reproducibly."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

SETS = {"rallies": "deepmind_rallies.json", "serves": "deepmind_serves.json"}
CREDIT = (
    'D\'Ambrosio et al., "Achieving Human Level Competitive Robot Table Tennis", '
    "ICRA 2025 (google-deepmind/competitive_robot_table_tennis, CC BY 4.0)"
)
# A record's fields: its id and the ball's state in the data's frame (m, m/s, rad/s).
STATE_FIELDS = (
    "pos_x", "pos_y", "pos_z", "vel_x", "vel_y", "vel_z", "w_vel_x", "w_vel_y", "w_vel_z",
)  # fmt: skip
MAX_SEED = 2**63 - 1


@dataclass(frozen=True)
class Shot:
    id: int
    state: np.ndarray  # [p, v, ω] in drake_tt's world frame (m, m/s, rad/s)


@dataclass(frozen=True)
class ShotFile:
    """A data file's records, checked: the shots towards the robot (file order), how many
    records move away from it, and the records skipped for a non-finite value (reason →
    count, e.g. ``"non-finite vel_y" → 1``)."""

    source: Path
    records: int
    shots: list[Shot]
    away: int = 0
    skipped: dict[str, int] = field(default_factory=dict)


def data_path(name: str) -> Path:
    """The shipped file of the set ``name`` ("rallies" or "serves")."""
    if name not in SETS:
        raise ValueError(f"unknown data set {name!r} (known: {', '.join(SETS)})")
    return Path(str(resources.files("drake_tt.data"))) / SETS[name]


def resolve_data(name_or_file: str | Path) -> Path:
    """A shipped set's file for its name ("rallies", "serves"), else the path itself."""
    text = str(name_or_file)
    return data_path(text) if text in SETS else Path(text)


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


def _finite(value) -> bool:
    """Finite as a float (an integer too large for one is not)."""
    try:
        return math.isfinite(value)
    except OverflowError:
        return False


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def read_shot_file(path: str | Path) -> ShotFile:
    """Reads and checks a data file: a JSON list of records, each with an integer ``id``
    (unique) and the numbers of :data:`STATE_FIELDS`. Raises ValueError naming the file,
    the record and the field for anything else; a record holding NaN or an infinity is
    skipped and counted, not silently dropped."""
    source = Path(path)
    where = str(source)
    try:
        raw = source.read_bytes()
    except IsADirectoryError:
        raise ValueError(f"{where!r} is a directory, not a data file") from None
    except OSError as err:
        raise ValueError(f"cannot read {where!r}: {err.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{where!r} is not a UTF-8 JSON text file") from None
    try:
        records = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(
            f"{where!r} is not valid JSON (line {err.lineno}, column {err.colno}: {err.msg})"
        ) from None
    except RecursionError:
        raise ValueError(f"{where!r} is nested too deeply to be a data file") from None
    if not isinstance(records, list):
        raise ValueError(
            f"{where!r} holds a JSON {type(records).__name__}; a data file is a list of "
            "records {id, pos_x, ..., w_vel_z}"
        )
    shots, seen, skipped, away = [], set(), {}, 0
    for index, record in enumerate(records):
        at = f"{where!r} record {index}"
        if not isinstance(record, dict):
            raise ValueError(
                f"{at} is a {type(record).__name__}, not a record {{id, pos_x, ..., w_vel_z}}"
            )
        missing = [key for key in ("id", *STATE_FIELDS) if key not in record]
        if missing:
            raise ValueError(f"{at} lacks {', '.join(missing)}")
        shot_id = record["id"]
        if isinstance(shot_id, float) and shot_id.is_integer():
            shot_id = int(shot_id)
        if not isinstance(shot_id, int) or isinstance(shot_id, bool):
            raise ValueError(f"{at}: id {record['id']!r} is not an integer")
        if shot_id in seen:
            raise ValueError(f"{at}: id {shot_id} appears twice")
        seen.add(shot_id)
        for key in STATE_FIELDS:
            if not _is_number(record[key]):
                raise ValueError(f"{at} (id {shot_id}): {key} {record[key]!r} is not a number")
        bad = [key for key in STATE_FIELDS if not _finite(record[key])]
        if bad:
            reason = f"non-finite {bad[0]}"
            skipped[reason] = skipped.get(reason, 0) + 1
            continue
        if record["vel_y"] < 0:
            shots.append(Shot(shot_id, to_world(record)))
        else:
            away += 1
    return ShotFile(source, len(records), shots, away, skipped)


def sample_shots(shots: list[Shot], count: int | None, seed: int) -> list[Shot]:
    """A seeded sample of ``count`` shots (all of them if fewer), kept in file order."""
    if count is not None and (isinstance(count, bool) or not 1 <= count):
        raise ValueError(f"count {count!r} must be at least 1")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ValueError(f"seed {seed!r} is not an integer")
    if not 0 <= seed <= MAX_SEED:
        raise ValueError(f"seed {seed} is outside [0, 2^63 - 1]")
    if count is None:
        return list(shots)
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(shots), size=min(count, len(shots)), replace=False)
    return [shots[i] for i in sorted(chosen)]


def load_shots(
    name: str = "rallies",
    count: int | None = None,
    seed: int = 2025,
    path: str | Path | None = None,
) -> list[Shot]:
    """The shots of a set that travel towards the robot, in file order; ``count`` draws a
    seeded sample of that many (kept in file order). Records with a non-finite value are
    left out (:func:`read_shot_file` counts them)."""
    source = Path(path) if path is not None else data_path(name)
    return sample_shots(read_shot_file(source).shots, count, seed)
