"""``drake-tt evaluate --rallies N``: N rallies between two robots from seeded real serves,
on Ray — a local Ray started by the command or an existing cluster, as
:mod:`drake_tt.evaluation.evaluate` plays shots.

Each Ray actor plays whole rallies (:func:`drake_tt.control.match.rally`); results stream
to ``DIR/rallies.jsonl``, one line per rally as it ends (its serve, length, the fault that
ended it and whose, every shot's hitter, landing and predicted P(legal), and the simulated
and wall time). ``DIR/rally_settings.json`` records what the run plays (the serves' file
and its SHA-256, sample seed, scenario and its cells by content, camera, compute charge,
reality, strategy, max shots, parameters) and a hash that every line carries; a re-run with
the same ``--out`` and settings plays only the rallies not yet there (those recorded as
``error`` again), with other settings it refuses. ``DIR/rally_summary.json`` (the length
distribution: median, mean, p10, p90, histogram; the faults; the simulation's speed) and
``DIR/rally_summary.png`` come at the end.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_tt.core.params import load_params, params_to_dict
from drake_tt.evaluation.evaluate import (
    EvaluateError,
    _cell_sha256,
    _reason,
    _sha256_bytes,
    _sha256_of,
    check_address,
    check_compute_s,
    prepare_for_append,
    stream_on_ray,
)
from drake_tt.evaluation.real_shots import data_path, read_shot_file
from drake_tt.output.serialize import (
    finite_json,
    rally_row_json,
    rally_summary_json,
    software_versions,
)

RESULTS_FILE = "rallies.jsonl"
SETTINGS_FILE = "rally_settings.json"
SUMMARY_FILE = "rally_summary.json"
PLOT_FILE = "rally_summary.png"
MAX_RALLIES = 100_000


@dataclass(frozen=True)
class RallyRunConfig:
    out: str
    rallies: int = 100
    seed: int = 2025  # the serves' sample
    scenario: str | None = None  # a shipped scenario or a file (default rally_kr6_rail)
    noise_m: float = 0.003
    latency_s: float = 0.02
    dropout: float = 0.02
    compute_s: float | None = None  # None: measured
    reality: bool = False
    strategy: str = "center"
    max_shots: int = 50
    params: str | None = None
    workers: int = 2
    address: str | None = None
    retries: int = 2


def _check(config: RallyRunConfig) -> None:
    for name, value, lo, hi in (("rallies", config.rallies, 1, MAX_RALLIES),
                                ("max_shots", config.max_shots, 1, 1000),
                                ("workers", config.workers, 1, 512),
                                ("retries", config.retries, 0, 20)):  # fmt: skip
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise EvaluateError(name, f"{value!r} is outside [{lo}, {hi}]")
    for name, value, lo, hi in (("noise_m", config.noise_m, 0.0, 0.1),
                                ("latency_s", config.latency_s, 0.0, 1.0),
                                ("dropout", config.dropout, 0.0, 0.9)):  # fmt: skip
        if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
            raise EvaluateError(name, f"{value!r} is outside [{lo:g}, {hi:g}]")
    if config.strategy not in ("auto", "center"):
        raise EvaluateError("strategy", f"{config.strategy!r} is not auto or center")
    check_compute_s(config.compute_s)


def run_settings(config: RallyRunConfig) -> dict:
    """What the run's rallies depend on (by content) and, for people, where it came from."""
    from drake_tt.robot.cell import load_cell
    from drake_tt.robot.world import load_scenario

    scenario = load_scenario(config.scenario)
    serves = data_path("serves")
    params = load_params(config.params)
    return {
        "serves": str(serves),
        "serves_sha256": _sha256_bytes(serves.read_bytes()),
        "rallies": config.rallies,
        "seed": config.seed,
        "scenario": scenario.source,
        "scenario_sha256": _sha256_bytes(Path(scenario.source).read_bytes()),
        "cells_sha256": [_cell_sha256(load_cell(r.cell)) for r in scenario.robots],
        "noise_m": float(config.noise_m) + 0.0,
        "latency_s": float(config.latency_s) + 0.0,
        "dropout": float(config.dropout) + 0.0,
        "compute_s": None if config.compute_s is None else float(config.compute_s) + 0.0,
        "reality": bool(config.reality),
        "strategy": config.strategy,
        "max_shots": config.max_shots,
        "params": config.params,
        "params_sha256": _sha256_of(dataclasses.asdict(params)),
    }


# The settings compared on a re-run (the number of rallies may grow: a resume plays more).
COMPARED = (
    "serves_sha256", "seed", "scenario_sha256", "cells_sha256", "noise_m", "latency_s",
    "dropout", "compute_s", "reality", "strategy", "max_shots", "params_sha256",
)  # fmt: skip


def settings_hash(settings: dict) -> str:
    return _sha256_of({key: settings.get(key) for key in COMPARED})


def _check_settings(out: Path, settings: dict) -> bool:
    path = out / SETTINGS_FILE
    if not path.exists():
        if (out / RESULTS_FILE).exists() and (out / RESULTS_FILE).stat().st_size > 0:
            raise EvaluateError("out", f"{str(out / RESULTS_FILE)!r} has no {SETTINGS_FILE}")
        return False
    try:
        stored = json.loads(path.read_text())["settings"]
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
        raise EvaluateError("out", f"{str(path)!r} is not a rally settings file") from None
    for key in COMPARED:
        if stored.get(key) != settings[key]:
            raise EvaluateError(
                "out",
                f"{str(out)!r} holds rallies played with {key} = {json.dumps(stored.get(key))}, "
                f"this run has {json.dumps(settings[key])}; give another --out",
            )
    return True


def scan_rallies(path: Path) -> tuple[list[dict], int]:
    """The rally lines of a results file and how many lines are not (skipped)."""
    if not path.is_file():
        return [], 0
    rows, bad = [], 0
    for line in path.read_bytes().decode("utf-8", errors="replace").split("\n"):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            bad += 1
            continue
        ok = isinstance(row, dict) and isinstance(row.get("rally_id"), int)
        if ok and isinstance(row.get("status"), str):
            rows.append(row)
        else:
            bad += 1
    return rows, bad


def legal_serves(config: RallyRunConfig) -> tuple[list, dict]:
    """The run's serves: the real serves in the seed's shuffled order, keeping the first
    ``config.rallies`` that are legal under the model — simulated alone, the ball bounces
    first on the server's half, then on the receiver's (a serve that touches the net or
    misses a half in the model would end the rally before either robot plays). Returns
    them and how many were tried, kept and left out (by the fault)."""
    params = load_params(config.params)
    serves = read_shot_file(data_path("serves")).shots
    order = list(serves)
    if config.rallies > len(order):
        raise EvaluateError(
            "rallies", f"{config.rallies} is more than the {len(order)} real serves towards the "
            "near robot",
        )  # fmt: skip
    np.random.default_rng(config.seed).shuffle(order)
    kept, left_out, tried = [], {}, 0
    for shot in order:
        if len(kept) == config.rallies:
            break
        tried += 1
        call = serve_call(shot.state, params)
        if _legal(call):
            kept.append(shot)
        else:
            key = "none" if call.fault is None else call.fault.value
            left_out[key] = left_out.get(key, 0) + 1
    if len(kept) < config.rallies:
        raise EvaluateError(
            "rallies", f"{config.rallies} asked for, but only {len(kept)} of the {len(order)} "
            "real serves are legal under the model",
        )  # fmt: skip
    return kept, {"tried": tried, "legal": len(kept), "not_legal": left_out}


def serve_call(state, params):
    """The rules' call on a serve flown alone (no robot), from the far end."""
    from drake_tt.sim.rules import call_rally
    from drake_tt.sim.simulator import simulate_ball

    return call_rally(simulate_ball(state, params, duration=2.0).events, params.geometry)


def _legal(call) -> bool:
    """Flown alone, a legal serve reaches the receiver after bouncing on both halves:
    its rally ends with the receiver's fault."""
    from drake_tt.sim.rules import NEAR, Fault

    return call.fault in (Fault.SECOND_BOUNCE, Fault.MISS) and call.fault_by == NEAR


def is_legal_serve(state, params) -> bool:
    """Whether a serve, flown alone, bounces on the server's half and then on the
    receiver's."""
    return _legal(serve_call(state, params))


class RallyWorker:
    """A Ray actor's body: plays whole rallies with one setting."""

    def __init__(self, config: RallyRunConfig, settings_hash_: str):
        self.config = config
        self.params = load_params(config.params)
        self.hash = settings_hash_[:16]
        self.name = f"{socket.gethostname()}:{os.getpid()}"
        self.software = software_versions()

    def run(self, rally_id: int, serve_id: int, state) -> dict:
        from drake_tt.control.match import rally
        from drake_tt.control.player import PlayerConfig
        from drake_tt.perception.camera import CameraConfig
        from drake_tt.planning.robust import measured_reality

        c = self.config
        # Even seeds: the far robot's camera takes the next one (rally.rally), so no two
        # rallies' cameras share a noise sequence.
        seed = (c.seed * 1_000_003 + 2 * rally_id) % 2**31
        try:
            camera = CameraConfig(noise_m=c.noise_m, latency_s=c.latency_s, dropout=c.dropout,
                                  seed=seed)  # fmt: skip
            reality = measured_reality(self.params).with_seed(seed) if c.reality else None
            result = rally(
                np.asarray(state, dtype=float), True, self.params, c.scenario, camera,
                PlayerConfig(compute_s=c.compute_s), strategy=c.strategy, reality=reality,
                max_shots=c.max_shots, serve_id=serve_id,
            )  # fmt: skip
            return rally_row_json(rally_id, serve_id, self.hash, self.name, self.software,
                                  result=result)  # fmt: skip
        except Exception as err:  # the rally's own failure, recorded with its cause
            return rally_row_json(rally_id, serve_id, self.hash, self.name, self.software,
                                  error=_reason(err))  # fmt: skip


def evaluate_rallies(config: RallyRunConfig, progress: bool = True) -> dict:
    """Plays the run's rallies (module doc); returns the summary."""
    from tqdm import tqdm

    _check(config)
    out = Path(config.out)
    if out.exists() and not out.is_dir():
        raise EvaluateError("out", f"{str(out)!r} exists and is not a folder")
    settings = run_settings(config)
    digest = settings_hash(settings)
    known = _check_settings(out, settings)
    check_address(config.address)
    chosen, serves_used = legal_serves(config)
    results_path = out / RESULTS_FILE
    rows, bad = scan_rallies(results_path)
    done = {r["rally_id"] for r in rows if r["status"] != "error"}
    todo = [(i, shot) for i, shot in enumerate(chosen) if i not in done]
    try:
        out.mkdir(parents=True, exist_ok=True)
        if not known:
            document = {"settings": settings, "hash": digest}
            (out / SETTINGS_FILE).write_text(json.dumps(document, indent=1) + "\n")
    except OSError as err:
        raise EvaluateError("out", f"cannot write {str(out)!r}: {err.strerror}") from None
    started = time.perf_counter()
    interrupted = False
    if todo:
        prepare_for_append(results_path)
        interrupted = _run(config, todo, digest, results_path, len(chosen), progress, tqdm)
    latest = {}
    for row in scan_rallies(results_path)[0]:
        if row["rally_id"] < len(chosen):
            latest[row["rally_id"]] = row
    final = [latest[k] for k in sorted(latest)]
    plot = None
    if final:
        plot = str(out / PLOT_FILE)
        plot_rallies(final, config, plot)
    summary = rally_summary_json(
        final, settings=settings, settings_hash=digest, played=len(todo),
        wall_s=time.perf_counter() - started, interrupted=interrupted, bad_lines=bad,
        plot=plot, parameters=params_to_dict(load_params(config.params)), serves=serves_used,
    )  # fmt: skip
    (out / SUMMARY_FILE).write_text(
        json.dumps(finite_json(summary), indent=1, allow_nan=False) + "\n"
    )
    return summary


def _run(config, todo, digest, results_path, total, progress, tqdm) -> bool:
    return stream_on_ray(
        config, RallyWorker, (config, digest), todo,
        lambda item: (item[0], item[1].id, item[1].state.tolist()),
        lambda item, reason: rally_row_json(item[0], item[1].id, digest[:16], None, None,
                                            error=reason),
        lambda row: json.dumps(finite_json(row), allow_nan=False), results_path, total,
        progress, tqdm, "rally",
    )  # fmt: skip


def plot_rallies(rows: list[dict], config: RallyRunConfig, path: str) -> None:
    """The rally lengths' histogram and the faults that ended the rallies."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    played = [r for r in rows if r["status"] == "played"]
    lengths = np.array([r["length"] for r in played], dtype=int)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 3.8), constrained_layout=True)
    if len(lengths):
        top = max(int(lengths.max()), 1)
        ax.hist(lengths, bins=np.arange(-0.5, top + 1.5, 1 if top <= 60 else max(1, top // 60)),
                color="tab:blue")  # fmt: skip
        median = float(np.median(lengths))
        ax.axvline(median, color="k", ls="--", lw=1)
        ax.text(median, ax.get_ylim()[1] * 0.92, f" median {median:g}", fontsize=8)
    title = f"{len(played)} rallies from real serves, up to {config.max_shots} shots"
    ax.set(xlabel="rally length (shots landed)", ylabel="rallies", title=title)
    faults: dict[str, int] = {}
    for r in played:
        key = r["fault"] or r["end"]
        faults[key] = faults.get(key, 0) + 1
    names = sorted(faults, key=faults.get, reverse=True)
    bx.barh(range(len(names)), [faults[n] for n in names], color="tab:orange")
    bx.set_yticks(range(len(names)), [n.replace("_", " ") for n in names])
    bx.invert_yaxis()
    bx.set(xlabel="rallies", title="how the rallies ended")
    fig.savefig(path, dpi=110)
    plt.close(fig)
