"""The robot cell: which arm, racket and table, where the arm stands, its ready pose, where
it can hit, and how it is controlled — one dataclass, loaded from YAML with Drake's typed
YAML loading (:func:`pydrake.common.yaml.yaml_load_typed`).

Joint names, counts and limits are not part of the cell: they come from the models (the
plant parsed from the URDF). The shipped cells live in ``drake_tt/robot/cells/`` (``kr6``, the
default); any YAML file of the same schema is a cell too.

(No ``from __future__ import annotations`` here: Drake's YAML loader reads the field types
at run time.)
"""

import copy
import dataclasses
import logging
import math
import time
import typing
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_load_typed
from pydrake.math import RigidTransform, RollPitchYaw

from drake_tt.core.params import MAX_DISTANCE

DEFAULT_CELL = "kr6"

log = logging.getLogger(__name__)


class CellError(ValueError):
    """A cell that cannot be loaded; the message is one line naming the problem."""


@dataclass
class Volume:
    """An axis-aligned box in W (m)."""

    x: list[float] = field(default_factory=lambda: [0.0, 0.0])
    y: list[float] = field(default_factory=lambda: [0.0, 0.0])
    z: list[float] = field(default_factory=lambda: [0.0, 0.0])


@dataclass
class TrackingGains:
    """Joint-space PID gains of the closed loop's inverse-dynamics controller."""

    kp: float = 900.0
    kd: float = 60.0
    ki: float = 0.0


@dataclass(frozen=True)
class HittingVolume:
    """A cell's hitting volume: the box (in W, m) where its arm can meet the ball with
    the face towards +x (tests sample the default cell's and check every point by inverse
    kinematics)."""

    x: tuple[float, float]
    y: tuple[float, float]
    z: tuple[float, float]

    @staticmethod
    def of(volume: Volume) -> "HittingVolume":
        return HittingVolume(x=tuple(volume.x), y=tuple(volume.y), z=tuple(volume.z))

    def contains(self, p: np.ndarray, margin: float = 0.0) -> bool:
        return all(
            lo - margin <= p[i] <= hi + margin
            for i, (lo, hi) in enumerate((self.x, self.y, self.z))
        )

    @property
    def center(self) -> np.ndarray:
        return np.array([np.mean(self.x), np.mean(self.y), np.mean(self.z)])


@dataclass
class RobotCell:
    name: str = ""
    arm_model: str = ""  # URDF file: next to the cell's YAML, else in drake_tt's models
    racket_model: str = ""
    table_model: str = ""
    base_frame: str = "base_link"
    flange_frame: str = "tool0"
    racket_handle_frame: str = "racket_handle"
    racket_frame: str = "racket"
    # An optional linear axis under the arm (URDF): its rail frame is welded to W at the
    # base pose, the arm's base frame to its carriage frame; "" for an arm on a fixed base.
    rail_model: str = ""
    rail_frame: str = "rail"
    carriage_frame: str = "carriage_top"
    base_position: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # m, in W
    base_rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    pedestal_width: float = 0.0  # m; 0 for no pedestal drawn under the base
    pedestal_length: float = 0.0  # m along y; 0 for a square pedestal
    home_q: list[float] = field(default_factory=list)  # the ready pose, the plant's order
    hitting_volume: Volume = field(default_factory=Volume)
    retry_volumes: list[Volume] = field(default_factory=list)
    max_racket_speed: float = 6.0  # m/s
    # The arm's reachability map (drake_tt.robot.reach; .npz next to the YAML or in the
    # models); "" for none: the ball program then only keeps hits in the hitting volume.
    reach_map: str = ""
    gains: TrackingGains = field(default_factory=TrackingGains)
    source: str = ""  # where it was loaded from (set by load_cell)

    @property
    def label(self) -> str:
        """How messages name the cell: its file, else its name."""
        return self.source or self.name

    def model_path(self, file_name: str) -> Path:
        """A model file of the cell: next to its YAML file first, then drake_tt's."""
        if self.source:
            local = Path(self.source).parent / file_name
            if local.is_file():
                return local
        return models_dir() / file_name

    @property
    def home(self) -> np.ndarray:
        return np.array(self.home_q, dtype=float)

    def volume(self) -> HittingVolume:
        return HittingVolume.of(self.hitting_volume)

    def retries(self) -> tuple[HittingVolume, ...]:
        return tuple(HittingVolume.of(v) for v in self.retry_volumes)

    def robot_models(self) -> list[str]:
        """The model files whose joints the robot moves: the rail's (if any), the arm's."""
        return [m for m in (self.rail_model, self.arm_model) if m]

    @property
    def has_rail(self) -> bool:
        return bool(self.rail_model)

    def base_pose(self) -> RigidTransform:
        """X_W,base: the arm's base frame in W (with a rail: the rail frame, where the
        arm's base is with the carriage at zero)."""
        rpy = RollPitchYaw(np.radians(self.base_rpy_deg))
        return RigidTransform(rpy, np.array(self.base_position, dtype=float))


def models_dir() -> Path:
    """The folder of the shipped URDFs and their package.xml."""
    return Path(str(resources.files("drake_tt.models")))


def default_hitting_volume() -> HittingVolume:
    """The default cell's hitting volume."""
    return load_cell().volume()


def shipped_cells() -> list[str]:
    folder = Path(str(resources.files("drake_tt.robot.cells")))
    return sorted(p.stem for p in folder.glob("*.yaml"))


def cell_path(name_or_file: str) -> Path:
    """The YAML file of a shipped cell's name, or the given file."""
    if name_or_file.endswith((".yaml", ".yml")) or "/" in name_or_file:
        return Path(name_or_file)
    folder = Path(str(resources.files("drake_tt.robot.cells")))
    path = folder / f"{name_or_file}.yaml"
    if not path.is_file():
        raise CellError(
            f"cell: no cell named {name_or_file!r} (shipped: {', '.join(shipped_cells())}; "
            "or give a .yaml file)"
        )
    return path


def load_cell(name_or_file: str | None = None) -> RobotCell:
    """Loads a cell by its shipped name (default ``kr6``) or from a YAML file; each file
    is parsed once per process, and every call gets its own copy.

    A cell from a file is checked in full when it loads: its fields' types and ranges
    (:func:`validate_cell`), then its models — every URDF parses, every frame it names
    exists, its ready pose lies within the joint limits (:func:`check_models`). The shipped
    cells pass the same checks in the test suite; loading them skips the model checks,
    which would cost a command that needs no plant the import of Drake's multibody."""
    name = name_or_file or DEFAULT_CELL
    path = cell_path(name)
    if not path.is_file():
        what = "a directory" if path.is_dir() else "no such file"
        raise CellError(f"cell: {str(path)!r}: {what}")
    shipped = path.resolve().parent == _shipped_folder().resolve()
    return copy.deepcopy(_load_cached(str(path.resolve()), not shipped))


def _shipped_folder() -> Path:
    return Path(str(resources.files("drake_tt.robot.cells")))


@lru_cache(maxsize=16)
def _load_cached(path: str, models: bool) -> RobotCell:
    from pydrake.common.yaml import yaml_load_data

    where = f"cell {path}"
    started = time.perf_counter()
    try:
        text = Path(path).read_text()
    except UnicodeDecodeError:
        raise CellError(f"{where}: not a text (YAML) file") from None
    except OSError as err:
        raise CellError(f"{where}: cannot read it: {err.strerror}") from None
    try:
        data = yaml_load_data(text)
    except yaml.YAMLError as err:
        raise CellError(f"{where}: not valid YAML: {_yaml_problem(err)}") from None
    if not isinstance(data, dict):
        got = "nothing" if data is None else repr(data)[:60]
        raise CellError(f"{where}: must be a mapping of cell fields (name: ..., ...), got {got}")
    try:
        cell = yaml_load_typed(schema=RobotCell, data=text)
    except Exception as err:  # Drake's loader raises RuntimeError, ValueError, TypeError, ...
        problem = _field_problem(RobotCell, data) or _first_line(err)
        raise CellError(f"{where}: {problem}") from None
    cell.source = path
    validate_cell(cell)
    if models:
        check_models(cell)
    what = "and its models " if models else ""
    log.debug(
        "loaded and checked cell %s %sin %.1f ms", path, what, (time.perf_counter() - started) * 1e3
    )
    return cell


def _first_line(err: BaseException) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def _yaml_problem(err: yaml.YAMLError) -> str:
    problem = getattr(err, "problem", None) or _first_line(err)
    mark = getattr(err, "problem_mark", None)
    return f"{problem} (line {mark.line + 1}, column {mark.column + 1})" if mark else problem


def _describe(kind) -> str:
    """A field's type in words."""
    words = {float: "a number", int: "an integer", str: "a string", bool: "true or false"}
    if typing.get_origin(kind) is list:
        (item,) = typing.get_args(kind)
        inner = words.get(item, getattr(item, "__name__", str(item)))
        return f"a list of {inner.removeprefix('a ').removeprefix('an ')}s"
    if dataclasses.is_dataclass(kind):
        return f"a mapping of {', '.join(f.name for f in dataclasses.fields(kind))}"
    return words.get(kind, getattr(kind, "__name__", str(kind)))


def _field_problem(schema, data, prefix: str = "") -> str | None:
    """The first field of ``data`` (YAML loaded as plain data) that Drake's typed loading of
    ``schema`` refuses, in words naming the field; None when no single field is to blame."""
    if not isinstance(data, dict):
        return f"{prefix.rstrip('.')} must be {_describe(schema)}, got {data!r}"
    kinds = {f.name: f.type for f in dataclasses.fields(schema)}
    for key, value in data.items():
        name = f"{prefix}{key}"
        if key not in kinds:
            return f"unknown field {name!r} (fields: {', '.join(kinds)})"
        kind = kinds[key]
        if dataclasses.is_dataclass(kind):
            problem = _field_problem(kind, value, name + ".")
        elif typing.get_origin(kind) is list and dataclasses.is_dataclass(typing.get_args(kind)[0]):
            if not isinstance(value, list):
                return (
                    f"{name} must be a list of {typing.get_args(kind)[0].__name__}, got {value!r}"
                )
            (item,) = typing.get_args(kind)
            problem = next(
                (p for i, v in enumerate(value) if (p := _field_problem(item, v, f"{name}[{i}]."))),
                None,
            )
        else:
            try:
                yaml_load_typed(schema=schema, data=yaml.safe_dump({key: value}))
                problem = None
            except Exception:
                problem = f"{name} must be {_describe(kind)}, got {value!r}"
        if problem:
            return problem
    return None


def validate_cell(cell: RobotCell) -> None:
    """Raises :class:`CellError` for a cell whose fields cannot describe a robot."""
    where = f"cell {cell.label}"
    for key in ("arm_model", "racket_model", "table_model", "rail_model"):
        name = getattr(cell, key)
        if key == "rail_model" and not name:
            continue
        if not name or not cell.model_path(name).is_file():
            raise CellError(f"{where}: {key} {name!r} is not a file next to it or in the models")
    for key, size in (("base_position", 3), ("base_rpy_deg", 3)):
        values = getattr(cell, key)
        if len(values) != size or not all(math.isfinite(v) for v in values):
            raise CellError(f"{where}: {key} must be {size} finite numbers, got {values}")
    if math.hypot(*cell.base_position) > MAX_DISTANCE:
        raise CellError(
            f"{where}: base_position {cell.base_position} m is more than {MAX_DISTANCE:g} m "
            "from the table's centre"
        )
    for key in ("pedestal_width", "pedestal_length"):
        value = getattr(cell, key)
        if not (math.isfinite(value) and 0.0 <= value <= MAX_DISTANCE):
            raise CellError(f"{where}: {key} {value} is outside [0, {MAX_DISTANCE:g}] m")
    for i, volume in enumerate([cell.hitting_volume, *cell.retry_volumes]):
        for axis in "xyz":
            lo_hi = getattr(volume, axis)
            what = "hitting_volume" if i == 0 else f"retry_volumes[{i - 1}]"
            if len(lo_hi) != 2 or not lo_hi[0] < lo_hi[1]:
                raise CellError(f"{where}: {what}.{axis} must be [low, high], got {lo_hi}")
            if not all(abs(v) <= MAX_DISTANCE for v in lo_hi):
                raise CellError(
                    f"{where}: {what}.{axis} {lo_hi} m reaches beyond {MAX_DISTANCE:g} m "
                    "of the table's centre"
                )
    if not all(math.isfinite(v) for v in cell.home_q):
        raise CellError(f"{where}: home_q must be finite angles, got {cell.home_q}")
    if not (0.0 < cell.max_racket_speed <= 15.0):
        raise CellError(f"{where}: max_racket_speed {cell.max_racket_speed} is outside (0, 15] m/s")
    gains = cell.gains
    finite = all(math.isfinite(v) for v in (gains.kp, gains.kd, gains.ki))
    if not finite or min(gains.kp, gains.kd) <= 0.0 or gains.ki < 0.0:
        raise CellError(
            f"{where}: gains must be finite with kp > 0, kd > 0, ki >= 0, "
            f"got kp {gains.kp}, kd {gains.kd}, ki {gains.ki}"
        )
    for name, value in (("kp", gains.kp), ("kd", gains.kd), ("ki", gains.ki)):
        if value > MAX_GAIN:
            raise CellError(
                f"{where}: gains.{name} {value:.3g} is outside [0, {MAX_GAIN:g}] (a stiffer "
                "loop needs integrator steps too short to simulate)"
            )


# The largest PID gain a cell may set (1/s^2 for kp): the shipped cells use kp 900, kd 60;
# kp 1e7 already takes the closed loop 5 s of integration, 1e300 never ends.
MAX_GAIN = 1e5


# The frames a cell names, and the model (field) each must belong to.
_FRAMES = (
    ("base_frame", "arm_model"),
    ("flange_frame", "arm_model"),
    ("racket_handle_frame", "racket_model"),
    ("racket_frame", "racket_model"),
    ("rail_frame", "rail_model"),
    ("carriage_frame", "rail_model"),
)


def check_models(cell: RobotCell) -> None:
    """Raises :class:`CellError` naming the field when the cell's models do not make a
    robot: a URDF that does not parse, a frame it names that its model lacks, an arm
    without joints, a ready pose of the wrong length or outside the joint limits."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    where = f"cell {cell.label}"
    plant = MultibodyPlant(time_step=0.0)
    parser = Parser(plant)
    parser.SetAutoRenaming(True)  # two fields naming one file: the frame checks tell
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    instances = {}
    for key in ("rail_model", "arm_model", "racket_model", "table_model"):
        name = getattr(cell, key)
        if not name:
            continue
        try:
            models = parser.AddModels(str(cell.model_path(name)))
        except Exception as err:  # Drake's parser raises RuntimeError (and a few others)
            raise CellError(f"{where}: {key} {name!r} does not parse: {_first_line(err)}") from None
        if len(models) != 1:
            raise CellError(f"{where}: {key} {name!r} holds {len(models)} models, not one")
        instances[key] = models[0]
    required = [*_FRAMES, ("table", "table_model")]
    for key, model in required:
        frame = getattr(cell, key, key)
        if model in instances and not plant.HasFrameNamed(frame, instances[model]):
            instance = instances[model]
            known = sorted(
                {plant.get_frame(i).name() for i in plant.GetFrameIndices(instance)} - {""}
            )
            field_name = key if hasattr(cell, key) else f"frame {key!r} of table_model"
            raise CellError(
                f"{where}: {field_name} {frame!r} is not a frame of {model} "
                f"{getattr(cell, model)!r} (its frames: {', '.join(known[:12])})"
            )
    arm = instances["arm_model"]
    if not any(plant.get_joint(i).num_positions() == 1 for i in plant.GetJointIndices(arm)):
        raise CellError(f"{where}: arm_model {cell.arm_model!r} has no joints: not an arm")
    try:
        weld_models(plant, cell, instances)
        plant.Finalize()
    except Exception as err:  # a model Drake cannot weld or finalise
        raise CellError(f"{where}: its models do not make one robot: {_first_line(err)}") from None
    robot = [instances[k] for k in ("rail_model", "arm_model") if k in instances]
    joints = [plant.get_joint(i) for instance in robot for i in plant.GetJointIndices(instance)]
    joints = sorted((j for j in joints if j.num_positions() == 1), key=lambda j: j.position_start())
    if len(joints) != plant.num_positions():
        raise CellError(f"{where}: only the rail's and the arm's joints may move, one axis each")
    names = [j.name() for j in joints]
    if len(cell.home_q) != len(joints):
        raise CellError(
            f"{where}: home_q has {len(cell.home_q)} angles for {len(joints)} joints "
            f"({', '.join(names)})"
        )
    for i, (q, joint) in enumerate(zip(cell.home_q, joints, strict=True)):
        lo, hi = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        if not lo <= q <= hi:
            raise CellError(
                f"{where}: home_q[{i}] = {q:g} is outside {joint.name()}'s limits "
                f"[{lo:.4g}, {hi:.4g}]"
            )


def weld_models(plant, cell: RobotCell, instances: dict) -> None:
    """Welds a cell's parsed models into one robot: the arm's base (or the rail) to W at
    the base pose, the arm's base to the rail's carriage, the racket's handle to the
    flange, the table to W. ``instances`` maps the model fields (``"arm_model"``, ...) to
    their model instances."""
    world = plant.world_frame()
    arm, racket = instances["arm_model"], instances["racket_model"]
    base = plant.GetFrameByName(cell.base_frame, arm)
    if cell.has_rail:
        rail = instances["rail_model"]
        plant.WeldFrames(world, plant.GetFrameByName(cell.rail_frame, rail), cell.base_pose())
        plant.WeldFrames(plant.GetFrameByName(cell.carriage_frame, rail), base)
    else:
        plant.WeldFrames(world, base, cell.base_pose())
    plant.WeldFrames(
        plant.GetFrameByName(cell.flange_frame, arm),
        plant.GetFrameByName(cell.racket_handle_frame, racket),
    )
    plant.WeldFrames(world, plant.GetFrameByName("table", instances["table_model"]))
