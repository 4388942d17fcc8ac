"""The rally's world: two robots and one table in one MultibodyPlant, described the way
Drake describes scenes — model directives (``add_model``, ``add_frame``, ``add_weld``) in a
scenario YAML read with Drake's typed loading (:func:`pydrake.common.yaml.yaml_load_typed`)
and processed by :func:`pydrake.multibody.parsing.ProcessModelDirectives`.

A scenario names its robots (``robots``) and says where each plays: ``end: near`` is the
end the project's frame W is written for (x < 0), ``end: far`` the other end. The models
are the directives'; what is the project's own — the hitting volume, the reach map, the
ready pose, the gains, the frames' names — stays in each robot's cell
(:mod:`drake_tt.robot.cell`), and a far robot's cell is the same file as a near one's:
its robot plays in its own frame S, W turned half a turn about z (the table and the net
are symmetric under that turn), so its planner sees the game as the near robot does.

A robot named ``a`` is found in the plant as the model instances ``a_arm``, ``a_racket``
and, when its cell has a rail, ``a_rail``; its base (or rail) must stand where its cell
puts it in S, which loading checks (one line naming the robot when it does not).
:func:`scenario_for_cells` writes the directives of two cells facing each other.
"""

import math
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.multibody.parsing import (
    ModelDirective,
    ModelDirectives,
    Parser,
    ProcessModelDirectives,
)
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder

from drake_tt.robot.cell import CellError, RobotCell, _yaml_problem, load_cell, models_dir
from drake_tt.robot.scene import PEDESTAL_COLOR, pedestal

ENDS = ("near", "far")
PACKAGE = "drake_tt_models"  # models/package.xml
DEFAULT_SCENARIO = "rally_kr6_rail"
BASE_TOLERANCE_M = 1e-6  # a robot's base against its cell's pose (m, and rad)

# S = W turned half a turn about z: the far end's frame.
X_WFAR = RigidTransform(RotationMatrix.MakeZRotation(math.pi), np.zeros(3))


def end_transform(end: str) -> RigidTransform:
    """X_WS: the frame the robot at ``end`` plays in."""
    return RigidTransform() if end == "near" else X_WFAR


def point_in_world(point, end: str) -> np.ndarray:
    """A point (x, y) or (x, y, z) of the frame of the robot at ``end`` in W (the far end
    turns x and y; its own inverse)."""
    p = np.array(point, dtype=float)
    if end == "far":
        p[0:2] *= -1.0
    return p


def to_side(state: np.ndarray, end: str) -> np.ndarray:
    """A ball state [p, v, ω] (9, in W) in the frame of the robot at ``end`` (the far end
    turns x and y of each vector; its own inverse)."""
    x = np.array(state, dtype=float)
    if end == "far":
        x[[0, 1, 3, 4, 6, 7]] *= -1.0
    return x


@dataclass
class RobotEntry:
    """One robot of a scenario: its name (the prefix of its model instances), its cell
    (a shipped name or a YAML file) and its end of the table."""

    name: str = ""
    cell: str = ""
    end: str = "near"


@dataclass
class RallyScenario:
    """A scenario file: its robots (two, one at each end) and the directives that build
    the world (Drake's ``ModelDirective``)."""

    robots: list[RobotEntry] = field(default_factory=list)
    directives: list[ModelDirective] = field(default_factory=list)
    source: str = ""  # where it was loaded from


def shipped_scenarios() -> list[str]:
    folder = Path(str(resources.files("drake_tt.robot.scenarios")))
    return sorted(p.stem for p in folder.glob("*.yaml"))


def load_scenario(name_or_file: str | None = None) -> RallyScenario:
    """A shipped scenario by name (default :data:`DEFAULT_SCENARIO`) or a YAML file;
    :class:`CellError` (one line) when it cannot be read or is not a rally of two robots."""
    name = name_or_file or DEFAULT_SCENARIO
    if name.endswith((".yaml", ".yml")) or "/" in name:
        path = Path(name)
    else:
        path = Path(str(resources.files("drake_tt.robot.scenarios"))) / f"{name}.yaml"
        if not path.is_file():
            raise CellError(
                f"scenario: no scenario named {name!r} (shipped: "
                f"{', '.join(shipped_scenarios())}; or give a .yaml file)"
            )
    if not path.is_file():
        what = "a directory" if path.is_dir() else "no such file"
        raise CellError(f"scenario: {str(path)!r}: {what}")
    return _load_cached(str(path.resolve()))


@lru_cache(maxsize=8)
def _load_cached(path: str) -> RallyScenario:
    import yaml

    where = f"scenario {path}"
    try:
        text = Path(path).read_text()
        data = yaml.safe_load(text.replace("!Rpy", ""))
    except UnicodeDecodeError:
        raise CellError(f"{where}: not a text (YAML) file") from None
    except yaml.YAMLError as err:
        raise CellError(f"{where}: not valid YAML: {_yaml_problem(err)}") from None
    if not isinstance(data, dict):
        raise CellError(f"{where}: must be a mapping with robots and directives")
    try:
        scenario = yaml_load_typed(schema=RallyScenario, data=text)
    except Exception as err:  # Drake's loader: RuntimeError, ValueError, ...
        lines = str(err).strip().splitlines()
        raise CellError(f"{where}: {lines[0] if lines else type(err).__name__}") from None
    scenario.source = path
    check_scenario(scenario)
    return scenario


def check_scenario(scenario: RallyScenario) -> None:
    where = f"scenario {scenario.source or '(built)'}"
    if len(scenario.robots) != 2:
        raise CellError(f"{where}: robots must list 2 robots, got {len(scenario.robots)}")
    ends = sorted(r.end for r in scenario.robots)
    if ends != ["far", "near"]:
        raise CellError(f"{where}: robots' ends must be one near and one far, got {ends}")
    names = [r.name for r in scenario.robots]
    if len(set(names)) != 2 or not all(n and n.isidentifier() for n in names):
        raise CellError(
            f"{where}: robots need two different names (letters, digits, _), got {names}"
        )


def scenario_for_cells(near: str | RobotCell, far: str | RobotCell) -> RallyScenario:
    """The scenario of two cells facing each other (robot ``a`` at the near end, ``b`` at
    the far end): the directives of the table and each robot, placed by its cell."""
    cells = [load_cell(c) if isinstance(c, str) else c for c in (near, far)]
    directives = [
        ModelDirective(add_model=_model("table", cells[0].table_model)),
        ModelDirective(add_weld=_weld("world", "table::table")),
    ]
    robots = []
    for name, end, cell in (("a", "near", cells[0]), ("b", "far", cells[1])):
        robots.append(RobotEntry(name=name, cell=cell.source or cell.name, end=end))
        X_WB = end_transform(end) @ cell.base_pose()
        frame = ModelDirective(add_frame=_frame(f"{name}_base", X_WB))
        directives.append(frame)
        base = f"{name}_base"
        if cell.has_rail:
            directives.append(
                ModelDirective(add_model=_model(f"{name}_rail", cell.rail_model, cell))
            )
            directives.append(
                ModelDirective(add_weld=_weld(base, f"{name}_rail::{cell.rail_frame}"))
            )
            base = f"{name}_rail::{cell.carriage_frame}"
        directives.append(ModelDirective(add_model=_model(f"{name}_arm", cell.arm_model, cell)))
        directives.append(ModelDirective(add_weld=_weld(base, f"{name}_arm::{cell.base_frame}")))
        directives.append(
            ModelDirective(add_model=_model(f"{name}_racket", cell.racket_model, cell))
        )
        directives.append(
            ModelDirective(
                add_weld=_weld(
                    f"{name}_arm::{cell.flange_frame}",
                    f"{name}_racket::{cell.racket_handle_frame}",
                )
            )
        )
    scenario = RallyScenario(robots=robots, directives=directives, source="")
    check_scenario(scenario)
    return scenario


def _uri(file_name: str, cell: RobotCell | None = None) -> str:
    if cell is not None and cell.source:
        local = Path(cell.source).parent / file_name
        if local.is_file():
            return f"file://{local.resolve()}"
    return f"package://{PACKAGE}/{file_name}"


def _model(name: str, file_name: str, cell: RobotCell | None = None):
    from pydrake.multibody.parsing import AddModel

    return AddModel(file=_uri(file_name, cell), name=name)


def _weld(parent: str, child: str):
    from pydrake.multibody.parsing import AddWeld

    return AddWeld(parent=parent, child=child)


def _frame(name: str, X: RigidTransform):
    from pydrake.common.schema import Transform
    from pydrake.multibody.parsing import AddFrame

    rpy = RollPitchYaw(X.rotation()).vector()
    transform = Transform(base_frame="world")
    transform.translation = X.translation()
    transform.set_rotation_rpy_deg(np.degrees(rpy))
    return AddFrame(name=name, X_PF=transform)


@dataclass
class WorldRobot:
    """One robot in the world plant."""

    name: str
    end: str
    cell: RobotCell  # its cell, in its own frame S
    instances: tuple[ModelInstanceIndex, ...]  # rail (if any), arm: the plant's order
    racket_frame: Frame
    position_indices: np.ndarray  # the plant's q indices of its joints, in its cell's order
    velocity_indices: np.ndarray
    actuator_indices: np.ndarray  # the plant's actuation entries, in its cell's order
    plant: MultibodyPlant  # the world's (for adapters that read its frames)

    @property
    def X_WS(self) -> RigidTransform:
        return end_transform(self.end)


@dataclass
class World:
    """Handles to what :func:`add_world` added."""

    scenario: RallyScenario
    plant: MultibodyPlant
    scene_graph: SceneGraph
    robots: tuple[WorldRobot, ...]  # near first


def add_world(builder: DiagramBuilder, scenario: RallyScenario, time_step: float = 0.0) -> World:
    """Adds the scenario's plant (finalised, continuous by default) and scene graph."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    where = f"scenario {scenario.source or '(built)'}"
    try:
        added = ProcessModelDirectives(
            ModelDirectives(directives=scenario.directives), plant, parser
        )
    except Exception as err:
        text = str(err).strip().splitlines()
        raise CellError(f"{where}: {text[0] if text else type(err).__name__}") from None
    entries = sorted(scenario.robots, key=lambda r: ENDS.index(r.end))
    files = {info.model_name: Path(info.model_path).resolve() for info in added}
    cells = []
    for entry in entries:
        try:
            cells.append(load_cell(entry.cell))
        except CellError as err:
            raise CellError(f"{where}: robot {entry.name}: {err}") from None
        _check_models(entry, cells[-1], files, where)
    _pedestals(plant, entries, cells)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    robots = []
    for entry, cell in zip(entries, cells, strict=True):
        robots.append(_robot(plant, context, entry, cell, where))
    return World(scenario, plant, scene_graph, tuple(robots))


def _check_models(entry: RobotEntry, cell: RobotCell, files: dict, where: str) -> None:
    """The robot's models in the scenario are its cell's (its planner plans with the
    cell's own plant): one line naming the first that is not."""
    keys = [("arm", cell.arm_model), ("racket", cell.racket_model)]
    if cell.has_rail:
        keys.insert(0, ("rail", cell.rail_model))
    for suffix, file_name in keys:
        name = f"{entry.name}_{suffix}"
        if name not in files:
            raise CellError(f"{where}: no model named {name!r} in its directives")
        expected = cell.model_path(file_name).resolve()
        if files[name] != expected:
            raise CellError(
                f"{where}: robot {entry.name}'s {suffix} is {files[name].name} in the "
                f"directives, its cell {cell.label} plans with {expected.name}"
            )


def _instance(plant, name: str, where: str) -> ModelInstanceIndex:
    if not plant.HasModelInstanceNamed(name):
        raise CellError(f"{where}: no model named {name!r} in its directives")
    return plant.GetModelInstanceByName(name)


def _robot(plant, context, entry: RobotEntry, cell: RobotCell, where: str) -> WorldRobot:
    arm = _instance(plant, f"{entry.name}_arm", where)
    racket = _instance(plant, f"{entry.name}_racket", where)
    instances = (arm,)
    if cell.has_rail:
        instances = (_instance(plant, f"{entry.name}_rail", where), arm)
    X_WS = end_transform(entry.end)
    if cell.has_rail:
        base = plant.GetFrameByName(cell.rail_frame, instances[0])
    else:
        base = plant.GetFrameByName(cell.base_frame, arm)
    X_SB = X_WS.inverse() @ base.CalcPoseInWorld(context)
    expected = cell.base_pose()
    gap = np.linalg.norm(X_SB.translation() - expected.translation())
    turn = np.linalg.norm(
        RollPitchYaw(X_SB.rotation().multiply(expected.rotation().inverse())).vector()
    )
    if gap > BASE_TOLERANCE_M or turn > BASE_TOLERANCE_M:
        raise CellError(
            f"{where}: robot {entry.name}'s base stands at "
            f"{np.round(X_SB.translation(), 4).tolist()} m in its end's frame, its cell "
            f"{cell.label} puts it at {np.round(expected.translation(), 4).tolist()} m"
        )
    joints = [plant.get_joint(i) for inst in instances for i in plant.GetJointIndices(inst)]
    joints = sorted((j for j in joints if j.num_positions() == 1), key=lambda j: j.position_start())
    actuators = {}
    for inst in instances:
        for index in plant.GetJointActuatorIndices(inst):
            actuator = plant.get_joint_actuator(index)
            actuators[int(actuator.joint().index())] = actuator.input_start()
    if len(joints) != len(cell.home_q):
        raise CellError(
            f"{where}: robot {entry.name} has {len(joints)} joints, its cell "
            f"{cell.label} {len(cell.home_q)}"
        )
    return WorldRobot(
        name=entry.name,
        end=entry.end,
        cell=cell,
        instances=instances,
        racket_frame=plant.GetFrameByName(cell.racket_frame, racket),
        position_indices=np.array([j.position_start() for j in joints]),
        velocity_indices=np.array([j.velocity_start() for j in joints]),
        actuator_indices=np.array([actuators[int(j.index())] for j in joints]),
        plant=plant,
    )


def racket_x_range(robot: WorldRobot, blade_radius: float) -> tuple[float, float]:
    """The x interval (W, m) no point of the robot's blade can ever leave, in any
    configuration: its arm's base origin (moved along its rail's travel) ± the arm's
    length — the sum of the distances between consecutive joint origins from the base to
    the racket frame (a revolute joint turns about its origin, so none can grow) — plus
    the blade's radius. The ball simulator evaluates a racket's contact guard only while
    the ball is near this interval."""
    plant = robot.plant
    context = plant.CreateDefaultContext()
    arm = robot.instances[-1]
    base_body = plant.GetFrameByName(robot.cell.base_frame, arm).body()
    by_child = {}
    for instance in (*robot.instances, robot.racket_frame.model_instance()):
        for index in plant.GetJointIndices(instance):
            joint = plant.get_joint(index)
            by_child[int(joint.child_body().index())] = joint
    body = robot.racket_frame.body()
    point = robot.racket_frame.GetFixedPoseInBodyFrame().translation()
    length = 0.0
    while body.index() != base_body.index():
        joint = by_child.get(int(body.index()))
        if joint is None or joint.type_name() not in ("revolute", "weld"):
            raise CellError(
                f"robot {robot.name}: cannot bound its reach (joint to {body.name()} is "
                f"{'missing' if joint is None else joint.type_name()})"
            )
        child_origin = joint.frame_on_child().GetFixedPoseInBodyFrame().translation()
        length += float(np.linalg.norm(point - child_origin))
        if joint.type_name() == "weld":
            length += float(np.linalg.norm(joint.X_FM().translation()))
        point = joint.frame_on_parent().GetFixedPoseInBodyFrame().translation()
        body = joint.parent_body()
    length += float(np.linalg.norm(point))  # to the base body's origin
    origin = plant.GetFrameByName(robot.cell.base_frame, arm).CalcPoseInWorld(context)
    x = float(origin.translation()[0])
    lo = hi = x
    if robot.cell.has_rail:  # the base moves with the rail's prismatic joints
        for index in plant.GetJointIndices(robot.instances[0]):
            joint = plant.get_joint(index)
            if joint.type_name() != "prismatic":
                continue
            R = joint.frame_on_parent().CalcPoseInWorld(context).rotation()
            along = float((R @ joint.translation_axis())[0])
            moves = [
                along * joint.position_lower_limits()[0],
                along * joint.position_upper_limits()[0],
            ]
            lo, hi = lo + min(*moves, 0.0), hi + max(*moves, 0.0)
    reach = length + blade_radius
    return lo - reach, hi + reach


def _pedestals(plant, entries, cells) -> None:
    """Each cell's pedestal (drawn only), turned to its end."""
    if not plant.geometry_source_is_registered():
        return
    for entry, cell in zip(entries, cells, strict=True):
        box = pedestal(cell)
        if box is not None:
            X, shape = box
            plant.RegisterVisualGeometry(
                plant.world_body(), end_transform(entry.end) @ X, shape,
                f"{entry.name}_pedestal", PEDESTAL_COLOR,
            )  # fmt: skip
