"""``drake-tt evaluate``: plan and play many real shots in closed loop on Ray — a local Ray
started by the command (``--workers``) or an existing cluster (``--address``).

Each Ray actor builds its cell, plant and programs once and plays many shots; the driver
builds them once first, so a cell the workers could not build is refused before Ray
starts. Results stream to ``DIR/results.jsonl``, one line per shot, written as they
come. ``DIR/settings.json`` records what the run plays (data file and its SHA-256,
sample, seed, cell, target, flight time, camera noise, parameters) and a hash of them;
every line carries that hash. A re-run with the same ``--out`` and the same settings
skips the shots already there (shots recorded as ``error`` are played again); with other
settings it refuses and changes nothing. A line that is not a result is skipped and
reported, never cut. A worker that dies mid-shot is restarted and the shot retried
(``--retries`` times), then recorded as ``error`` with the reason; Ctrl-C leaves only
whole lines. ``DIR/summary.json`` and ``DIR/summary.png`` come at the end.
:func:`shot_outcome` is the one implementation of "play one shot", also used by the
benchmark's real-shot part. Ray is needed by this command only
(``pip install drake_tt[cluster]``).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import re
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_tt.core.params import Params, load_params, params_to_dict
from drake_tt.evaluation.real_shots import read_shot_file, resolve_data, sample_shots
from drake_tt.output.serialize import (
    dump_row,
    evaluate_row_json,
    evaluate_settings_json,
    evaluate_summary_json,
    failure_reasons,
    finite_json,
    shot_error_json,
    shot_played_json,
    shot_rally_json,
    software_versions,
    volume_retries,  # noqa: F401  (the results file's readers use it from here)
)
from drake_tt.perception.camera import MAX_SEED

CRASH_HOOK = "DRAKE_TT_EVALUATE_CRASH"  # tests: "id[:marker],..." makes a worker die
RESULTS_FILE = "results.jsonl"
SETTINGS_FILE = "settings.json"
# The settings a run's results depend on, compared in this order on a re-run; each is
# named by the EvaluateConfig field (the parameter) it comes from.
COMPARED_SETTINGS = {
    "data_sha256": "data",
    "sample": "sample",
    "seed": "seed",
    "cell_sha256": "cell",
    "target": "target",
    "flight_time_s": "flight_time",
    "noise_m": "noise_m",
    "compute_s": "compute_s",
    "params_sha256": "params",
}
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")
CONNECT_TIMEOUT_S = 5.0  # for the cluster's address, before Ray is asked to join it


class EvaluateError(ValueError):
    """A setting of the evaluation cannot be used; ``parameter`` names the
    :class:`EvaluateConfig` field."""

    def __init__(self, parameter: str, detail: str):
        super().__init__(f"{parameter}: {detail}")
        self.parameter, self.detail = parameter, detail


@dataclass(frozen=True)
class EvaluateConfig:
    data: str  # a data file, or a shipped set's name ("rallies", "serves")
    out: str
    sample: int | None = None
    seed: int = 2025
    cell: str = "kr6"
    target: tuple[float, float] = (0.9, 0.0)
    flight_time: float = 0.45
    noise_m: float = 0.0  # > 0: the player loop with a camera of this σ
    compute_s: float | None = None  # the player's compute charge (PlayerConfig.compute_s)
    params: str | None = None
    workers: int = 2
    address: str | None = None
    retries: int = 2


def camera_seed(shot_id: int) -> int:
    """The camera's seed for a shot: its id folded into the seed's range (ids are any
    integers; a seed is 0 … 2^32 − 1), the same for the same id on every run."""
    return int(shot_id) % (MAX_SEED + 1)


def shot_outcome(kinematics, params: Params, state, target, flight_time, noise_m=0.0, seed=0,
                 compute_s=None):  # fmt: skip
    """One shot planned and played in closed loop: perfect information (``plan_rally``)
    when ``noise_m`` is 0, else the player loop with a camera of that σ, each plan charged
    ``compute_s`` (see :class:`PlayerConfig`; None: its measured wall time). A dict of
    plain values (the JSONL line's outcome).

    In both modes the incoming ball is classified by the same perfect-information ball
    plan: a ball that misses the table (``incoming_invalid``) or that the arm cannot
    meet (``out_of_reach``) is recorded as such and not played."""
    from drake_tt.planning.ball_program import BallRequest, PlannerOptions, plan_ball

    state = np.asarray(state, dtype=float)
    target = np.asarray(target, dtype=float)
    started = time.perf_counter()
    if noise_m > 0.0:
        from drake_tt.control.player import PlayerConfig, play
        from drake_tt.perception.camera import CameraConfig

        request = BallRequest(state, target, flight_time)
        ball = plan_ball(request, params, options=PlannerOptions.for_cell(kinematics.cell))
        result = None
        if ball.hit is not None and not ball.out_of_reach:
            result = play(request, params, kinematics.cell,
                          camera=CameraConfig(noise_m=noise_m, seed=seed),
                          config=PlayerConfig(compute_s=compute_s))  # fmt: skip
        return shot_played_json(ball, result, time.perf_counter() - started)
    from drake_tt.control.rally import plan_rally

    rally = plan_rally(BallRequest(state, target, flight_time), params, kinematics=kinematics)
    return shot_rally_json(rally, target, time.perf_counter() - started)


def _first_line(text: str) -> str:
    lines = [line.strip() for line in ANSI.sub("", text).splitlines() if line.strip()]
    return lines[0] if lines else ""


def _reason(err: BaseException) -> str:
    """The real cause of a failed shot in one line: the worker's own exception (not Ray's
    wrapper), without colour codes."""
    cause = getattr(err, "cause", None)
    if isinstance(cause, BaseException) and cause is not err:
        err = cause
    text = _first_line(str(err))
    return (f"{type(err).__name__}: {text}" if text else type(err).__name__)[:300]


class ShotWorker:
    """A Ray actor's body: the cell's models and programs built once, many shots played."""

    def __init__(self, cell: str, params_file: str | None, target, flight_time, noise_m,
                 settings_row: dict | None = None, crash: str = "",
                 compute_s: float | None = None):  # fmt: skip
        from drake_tt.robot.cell import load_cell
        from drake_tt.robot.scene import ArmKinematics

        self.kinematics = ArmKinematics(load_cell(cell))
        self.params = load_params(params_file)
        self.target, self.flight_time, self.noise_m = target, flight_time, noise_m
        self.compute_s = compute_s
        self.settings_row = dict(settings_row or {})
        self.crash = crash
        self.name = f"{socket.gethostname()}:{os.getpid()}"
        self.software = software_versions()  # this worker's, which a cluster may vary

    def run(self, shot_id: int, state) -> dict:
        _crash_if_asked(shot_id, self.crash)
        try:
            outcome = shot_outcome(self.kinematics, self.params, state, self.target,
                                   self.flight_time, self.noise_m, seed=camera_seed(shot_id),
                                   compute_s=self.compute_s)  # fmt: skip
        except Exception as err:  # the shot's own failure, recorded with its cause
            outcome = shot_error_json(_reason(err))
        return evaluate_row_json(shot_id, state, self.name, self.settings_row, outcome,
                                 self.software)  # fmt: skip


def _crash_if_asked(shot_id: int, spec: str) -> None:
    """The test hook: die (as a killed or out-of-memory worker would) on the listed shots;
    with a marker file only the first time."""
    for item in filter(None, spec.split(",")):
        wanted, _, marker = item.partition(":")
        if int(wanted) != shot_id:
            continue
        if marker and Path(marker).exists():
            return
        if marker:
            Path(marker).write_text("crashed once\n")
        os._exit(1)


# Results file ------------------------------------------------------------------------


def scan_results(path: Path) -> tuple[list[dict], list[tuple[int, str]]]:
    """The result lines of a results file and the lines that are not results (line
    number, why), which are skipped, never removed. Reads only."""
    if not path.exists():
        return [], []
    if not path.is_file():
        raise EvaluateError("out", f"{str(path)!r} is not a regular file")
    try:
        text = path.read_bytes().decode("utf-8", errors="replace")
    except OSError as err:
        raise EvaluateError("out", f"cannot read {str(path)!r}: {err.strerror}") from None
    rows, bad = [], []
    lines = text.split("\n")
    for number, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except (json.JSONDecodeError, RecursionError):
            torn = number == len(lines)  # no newline after it: cut by a kill mid-write
            bad.append((number, "a torn last line" if torn else "not JSON"))
            continue
        if not isinstance(row, dict) or not _is_shot_id(row.get("shot_id")):
            bad.append((number, "not a result line (no integer shot_id)"))
        elif not isinstance(row.get("status"), str) or not isinstance(row.get("legal"), bool):
            bad.append((number, "not a result line (no status or legal)"))
        else:
            rows.append(row)
    return rows, bad


def _is_shot_id(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def read_results(path: Path) -> list[dict]:
    """The result lines of a results file (see :func:`scan_results`)."""
    return scan_results(Path(path))[0]


def prepare_for_append(path: Path) -> None:
    """Makes the file end with a newline before lines are appended: a torn last line
    (not JSON, no newline: a kill mid-write) is cut off; any other last line keeps its
    text and gets its newline."""
    if not path.exists() or path.stat().st_size == 0:
        return
    data = path.read_bytes()
    if data.endswith(b"\n"):
        return
    start = data.rfind(b"\n") + 1
    try:
        json.loads(data[start:].decode("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError):
        with open(path, "r+b") as f:
            f.truncate(start)
        return
    with open(path, "ab") as f:
        f.write(b"\n")


# Settings ----------------------------------------------------------------------------


def _sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _sha256_of(obj) -> str:
    return _sha256_bytes(json.dumps(obj, sort_keys=True, allow_nan=False).encode())


def _cell_sha256(cell) -> str:
    """The cell's YAML and the model files it names, by content."""
    digest = hashlib.sha256()
    digest.update(Path(cell.source).read_bytes() if cell.source else repr(cell).encode())
    for key in ("arm_model", "racket_model", "table_model", "rail_model", "reach_map"):
        name = getattr(cell, key, "")
        if not name:
            continue
        path = cell.model_path(name)
        digest.update(f"\n{key}={name}\n".encode())
        if path.is_file():
            digest.update(path.read_bytes())
    return digest.hexdigest()


def run_settings(config: EvaluateConfig, data_file: Path, cell, params: Params) -> dict:
    """What the run's results depend on: the compared settings (by content) and, for
    people, where they came from."""
    return {
        "data": str(data_file),
        "data_sha256": _sha256_bytes(data_file.read_bytes()),
        "sample": config.sample,
        "seed": config.seed,
        "cell": config.cell,
        "cell_sha256": _cell_sha256(cell),
        # + 0.0: -0.0 and 0.0 are one setting (and would hash apart)
        "target": [float(v) + 0.0 for v in config.target],
        "flight_time_s": float(config.flight_time),
        "noise_m": float(config.noise_m) + 0.0,
        "compute_s": None if config.compute_s is None else float(config.compute_s) + 0.0,
        "params": config.params,
        "params_sha256": _sha256_of(dataclasses.asdict(params)),
    }


def settings_hash(settings: dict) -> str:
    return _sha256_of({key: settings.get(key) for key in COMPARED_SETTINGS})


def _shown(settings: dict, key: str) -> str:
    name = {"data_sha256": "data", "cell_sha256": "cell", "params_sha256": "params"}.get(key)
    value = settings.get(key)
    if name is None:
        return json.dumps(value)
    label = settings.get(name)
    label = "defaults" if label is None and name == "params" else label
    return f"{label} (sha256 {str(value)[:12]})"


def _check_settings(out: Path, settings: dict) -> bool:
    """Refuses (naming the first differing setting) an OUT that holds another run;
    True when OUT already holds this run's settings."""
    path, results = out / SETTINGS_FILE, out / RESULTS_FILE
    if not path.exists():
        if results.exists() and results.is_file() and results.stat().st_size > 0:
            raise EvaluateError(
                "out",
                f"{str(results)!r} has no {SETTINGS_FILE} beside it, so the settings its "
                "lines were played with are unknown; give another --out",
            )
        return False
    try:
        stored = json.loads(path.read_text())["settings"]
        if not isinstance(stored, dict):
            raise TypeError
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
        raise EvaluateError("out", f"{str(path)!r} is not a settings file of evaluate") from None
    for key, parameter in COMPARED_SETTINGS.items():
        if stored.get(key) != settings[key]:
            raise EvaluateError(
                parameter,
                f"{str(out)!r} holds a run played with {_shown(stored, key)}, this run "
                f"has {_shown(settings, key)}; give another --out (or the same settings "
                "to resume)",
            )
    return True


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise EvaluateError("out", f"{str(out)!r} exists and is not a folder")
    for name in (RESULTS_FILE, SETTINGS_FILE):
        if (out / name).exists() and not (out / name).is_file():
            raise EvaluateError("out", f"{str(out / name)!r} is not a regular file")
    folder = out if out.exists() else next((p for p in out.parents if p.exists()), Path("."))
    if not folder.is_dir() or not os.access(folder, os.W_OK | os.X_OK):
        raise EvaluateError("out", f"cannot write in {str(folder)!r}")
    if (out / RESULTS_FILE).exists() and not os.access(out / RESULTS_FILE, os.W_OK):
        raise EvaluateError("out", f"{str(out / RESULTS_FILE)!r} is not writable")


# Checks before any work --------------------------------------------------------------


def check_address(address: str | None) -> None:
    """``None`` (a local Ray), ``auto`` or ``[ray://]HOST:PORT`` whose port answers
    within a few seconds; raises :class:`EvaluateError` naming ``address`` otherwise."""
    if address is None or address == "auto":
        return
    host, _, port = address.removeprefix("ray://").rpartition(":")
    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise EvaluateError(
            "address", f"{address!r} is not 'auto' or HOST:PORT (port in [1, 65535])"
        )
    try:
        socket.create_connection((host.strip("[]"), int(port)), CONNECT_TIMEOUT_S).close()
    except OSError as err:
        why = err.strerror or type(err).__name__
        raise EvaluateError("address", f"no Ray cluster answers at {address!r} ({why})") from None


def _check_numbers(config: EvaluateConfig, geometry) -> None:
    from drake_tt.core.geometry import check_target

    try:
        check_target(config.target, geometry)
    except ValueError as err:
        raise EvaluateError("target", str(err).removeprefix("target ")) from None
    for name, value, lo, hi in (
        ("flight_time", config.flight_time, 0.0, 5.0),
        ("noise_m", config.noise_m, 0.0, 0.1),
    ):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and lo <= value <= hi):
            raise EvaluateError(name, f"{value!r} is outside [{lo:g}, {hi:g}]")
    if config.flight_time <= 0.0:
        raise EvaluateError("flight_time", f"{config.flight_time!r} must be > 0")
    check_compute_s(config.compute_s)
    for name, value, lo, hi in (("workers", config.workers, 1, 512),
                                ("retries", config.retries, 0, 20)):  # fmt: skip
        if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
            raise EvaluateError(name, f"{value!r} is outside [{lo}, {hi}]")


def check_compute_s(compute_s: float | None) -> None:
    """The player's compute charge (None: measured), in the player's own range."""
    if compute_s is not None:
        from drake_tt.control.player import PlayerConfig, PlayerConfigError

        try:
            PlayerConfig(compute_s=compute_s)
        except PlayerConfigError as err:
            raise EvaluateError("compute_s", str(err).removeprefix("compute_s ")) from None


def _load_shots(config: EvaluateConfig):
    data_file = resolve_data(config.data)
    try:
        found = read_shot_file(data_file)
    except ValueError as err:
        raise EvaluateError("data", str(err)) from None
    try:
        shots = sample_shots(found.shots, config.sample, config.seed)
    except ValueError as err:
        parameter = "seed" if str(err).startswith("seed") else "sample"
        raise EvaluateError(parameter, str(err).partition(" ")[2]) from None
    if not shots:
        skipped = sum(found.skipped.values())
        raise EvaluateError(
            "data",
            f"{str(data_file)!r} holds no shot towards the robot (vel_y < 0): "
            f"{found.records} records, {found.away} away from it, {skipped} with a "
            "non-finite value",
        )
    return data_file, found, shots


def _build_models(config: EvaluateConfig) -> None:
    """Builds the cell's models once here, as every worker will."""
    from drake_tt.planning.ball_program import PlannerOptions
    from drake_tt.robot.cell import CellError, load_cell
    from drake_tt.robot.scene import ArmKinematics

    cell = load_cell(config.cell)
    try:
        ArmKinematics(cell)
        PlannerOptions.for_cell(cell)
    except CellError:
        raise
    except Exception as err:  # Drake's parsers raise RuntimeError with the cause
        raise CellError(
            f"--cell {cell.source or config.cell}: its models cannot be built: "
            f"{_first_line(str(err)) or type(err).__name__}"
        ) from None


# The run -----------------------------------------------------------------------------


def evaluate(
    config: EvaluateConfig, progress: bool = True, warn: Callable[[str], None] | None = None
) -> dict:
    """Runs the evaluation (see the module docstring); returns the summary. Every
    setting is checked, the cell built and OUT's earlier settings compared before
    anything is written or Ray is started; ``warn`` gets one line per notice (skipped
    records or result lines; default: standard error)."""
    from tqdm import tqdm

    warn = warn or (lambda text: print(text, file=sys.stderr))
    out = Path(config.out)
    results_path = out / RESULTS_FILE
    params = load_params(config.params)
    _check_numbers(config, params.geometry)
    data_file, found, shots = _load_shots(config)
    _check_out(out)
    from drake_tt.robot.cell import load_cell

    settings = run_settings(config, data_file, load_cell(config.cell), params)
    digest = settings_hash(settings)
    known = _check_settings(out, settings)
    rows, bad = scan_results(results_path)
    foreign = [r for r in rows if r.get("settings_hash") != digest[:16]]
    if foreign:
        raise EvaluateError(
            "out",
            f"{str(results_path)!r} holds lines played with other settings (shot "
            f"{foreign[0]['shot_id']}: settings_hash {foreign[0].get('settings_hash')}, "
            f"this run {digest[:16]}); give another --out",
        )
    _build_models(config)
    check_address(config.address)
    if found.skipped:
        counts = ", ".join(f"{n} with a {why}" for why, n in found.skipped.items())
        warn(f"evaluate: skipped records of {data_file}: {counts}")
    if bad:
        lines = ", ".join(f"line {n} ({why})" for n, why in bad[:5])
        more = f" and {len(bad) - 5} more" if len(bad) > 5 else ""
        warn(f"evaluate: {results_path}: skipped {len(bad)} lines that are not results: "
             f"{lines}{more}")  # fmt: skip
    try:
        out.mkdir(parents=True, exist_ok=True)
        if not known:
            payload = evaluate_settings_json(settings, digest)
            (out / SETTINGS_FILE).write_text(json.dumps(payload, indent=1) + "\n")
    except OSError as err:
        raise EvaluateError("out", f"cannot write {str(out)!r}: {err.strerror}") from None
    done = {row["shot_id"] for row in rows if row["status"] != "error"}
    todo = [s for s in shots if s.id not in done]
    row_settings = {
        "settings_hash": digest[:16],
        "cell": config.cell,
        "target": settings["target"],
        "flight_time_s": settings["flight_time_s"],
        "noise_m": settings["noise_m"],
    }
    started = time.perf_counter()
    interrupted = False
    if todo:
        prepare_for_append(results_path)
        interrupted = _run_on_ray(config, todo, results_path, len(shots), progress, tqdm,
                                  row_settings)  # fmt: skip
    wanted = {s.id for s in shots}
    latest: dict[int, dict] = {}
    for row in read_results(results_path):  # the last line of a shot counts
        if row["shot_id"] in wanted:
            latest[row["shot_id"]] = row
    final = list(latest.values())
    wall_s = time.perf_counter() - started
    plot = None
    if final:
        plot_summary(final, config, out / "summary.png")
        plot = str(out / "summary.png")
    summary = evaluate_summary_json(
        final,
        data=str(data_file),
        cell=config.cell,
        target=config.target,
        flight_time_s=config.flight_time,
        noise_m=config.noise_m,
        wall_s=wall_s,
        played=len(todo),
        settings_hash=digest,
        errors_now=sum(latest.get(s.id, {}).get("status") == "error" for s in todo),
        interrupted=interrupted,
        skipped_records=found.skipped,
        bad_result_lines=len(bad),
        plot=plot,
        parameters=params_to_dict(params),
    )
    (out / "summary.json").write_text(
        json.dumps(finite_json(summary), indent=1, allow_nan=False) + "\n"
    )
    return summary


def _start_ray(config: EvaluateConfig):
    import ray

    try:
        ray.init(
            address=config.address,
            num_cpus=None if config.address else config.workers,
            include_dashboard=False,
            log_to_driver=False,
        )
    except Exception as err:  # Ray raises ValueError, ConnectionError, RuntimeError, ...
        parameter = "address" if config.address else "workers"
        raise EvaluateError(parameter, f"Ray did not start: {_reason(err)}") from None


def _run_on_ray(config, todo, results_path, total, progress, tqdm, row_settings) -> bool:
    crash = os.environ.get(CRASH_HOOK, "")
    return stream_on_ray(
        config, ShotWorker,
        (config.cell, config.params, config.target, config.flight_time, config.noise_m,
         row_settings, crash, config.compute_s),
        todo, lambda shot: (shot.id, shot.state.tolist()),
        lambda shot, reason: evaluate_row_json(shot.id, shot.state, None, row_settings,
                                               shot_error_json(reason)),
        dump_row, results_path, total, progress, tqdm, "shot",
    )  # fmt: skip


def stream_on_ray(
    config,
    worker_class,
    worker_args: tuple,
    todo: list,
    call_args,
    error_row,
    dump,
    results_path: Path,
    total: int,
    progress: bool,
    tqdm,
    unit: str,
) -> bool:
    """Plays ``todo`` on Ray actors of ``worker_class(*worker_args)`` (one per local worker,
    or per CPU of a cluster), each item by ``actor.run(*call_args(item))``, and appends
    each result's ``dump(row)`` to ``results_path`` as it comes (a call that Ray lost is
    recorded as ``error_row(item, reason)``). Returns whether Ctrl-C interrupted it."""
    import ray
    from ray.exceptions import RayError

    started_here = not ray.is_initialized()
    if started_here:
        _start_ray(config)
    remote = ray.remote(num_cpus=1, max_restarts=-1, max_task_retries=config.retries)
    Worker = remote(worker_class)
    count = (
        config.workers if not config.address else max(1, int(ray.cluster_resources().get("CPU", 1)))
    )
    actors = [Worker.remote(*worker_args) for _ in range(count)]
    queue = list(todo)
    pending = {}

    def submit(actor):
        if queue:
            item = queue.pop(0)
            pending[actor.run.remote(*call_args(item))] = (item, actor)

    interrupted = False
    bar = tqdm(total=total, initial=total - len(todo), disable=not progress, unit=unit)
    try:
        with open(results_path, "a") as f, bar:
            try:
                for actor in actors:
                    submit(actor)
                while pending:
                    ready, _ = ray.wait(list(pending), num_returns=1)
                    item, actor = pending.pop(ready[0])
                    try:
                        row = ray.get(ready[0])
                    except RayError as err:
                        row = error_row(item, _reason(err))
                    f.write(dump(row) + "\n")
                    f.flush()
                    bar.update(1)
                    submit(actor)
            except KeyboardInterrupt:
                interrupted = True
                print(f"\ninterrupted: {results_path} holds only whole lines; run the same "
                      "command again to resume", file=sys.stderr)  # fmt: skip
    finally:
        for actor in actors:
            ray.kill(actor)
        if started_here:
            ray.shutdown()
    return interrupted


def plot_summary(rows: list[dict], config: EvaluateConfig, path: Path) -> None:
    """Landings on the table, the legal rate over incoming speed and spin, the reasons."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from drake_tt.output.plots import draw_table_top

    fig, axes = plt.subplots(1, 4, figsize=(19, 4.2), constrained_layout=True)
    ax = axes[0]
    draw_table_top(ax)
    landings = np.array([r["landing"] for r in rows if r["legal"] and r.get("landing")])
    if len(landings):
        ax.plot(landings[:, 0], landings[:, 1], ".", color="orange", ms=3)
    ax.plot(*config.target, "x", color="w", ms=12, mew=3)
    ax.set(xlim=(-0.1, 1.5), ylim=(-0.9, 0.9), xlabel="x (m)", ylabel="y (m)",
           title=f"legal returns: {len(landings)} of {len(rows)} shots")  # fmt: skip
    ax.set_aspect("equal")
    valid = [r for r in rows if not r.get("incoming_invalid") and r["status"] != "error"]
    for ax, label, value in (
        (axes[1], "incoming speed (m/s)", lambda r: np.linalg.norm(r["incoming"][3:6])),
        (axes[2], "incoming spin (rad/s)", lambda r: np.linalg.norm(r["incoming"][6:9])),
    ):
        if not valid:
            continue
        x = np.array([value(r) for r in valid])
        ok = np.array([r["legal"] for r in valid], dtype=float)
        edges = np.quantile(x, np.linspace(0, 1, 9))
        centres, rates = [], []
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            inside = (x >= lo) & (x <= hi)
            if inside.any():
                centres.append(0.5 * (lo + hi))
                rates.append(100 * ok[inside].mean())
        ax.plot(centres, rates, "o-")
        ax.set(xlabel=label, ylabel="legal returns (%)", ylim=(0, 105),
               title="legal rate (landing shots, 8 equal-count bins)")  # fmt: skip
        ax.grid(alpha=0.3)
    reasons = failure_reasons(rows)
    ax = axes[3]
    names = list(reasons)[:8]
    ax.barh(range(len(names)), [reasons[n] for n in names])
    ax.set_yticks(range(len(names)), names, fontsize=7)
    ax.invert_yaxis()
    ax.set(xlabel="shots", title="why shots were not returned")
    fig.savefig(path, dpi=100)
    plt.close(fig)
