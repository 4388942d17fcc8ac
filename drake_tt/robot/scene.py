"""The robot's scene: a MultibodyPlant with the arm, its racket and the table.

:func:`add_scene` is the one place where the models are loaded; every program (the arm
optimiser, the closed loop, the replays) builds on it. :class:`ArmKinematics` holds the
racket's forward kinematics and the arm's limits.

Which arm, where it stands and its ready pose come from the robot cell
(:mod:`drake_tt.robot.cell`); the default cell's arm stands behind our end of the table
(x < 0) on a pedestal, facing +x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Box, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex
from pydrake.systems.framework import Context, DiagramBuilder

from drake_tt.core.params import TableGeometry
from drake_tt.robot.cell import CellError, RobotCell, load_cell, models_dir, weld_models


@dataclass
class Scene:
    """Handles to what :func:`add_scene` added."""

    cell: RobotCell
    plant: MultibodyPlant
    scene_graph: SceneGraph
    arm: ModelInstanceIndex
    racket_model: ModelInstanceIndex
    table: ModelInstanceIndex
    racket_frame: Frame  # frame "racket": origin at the face centre, z = face normal
    flange_frame: Frame  # tool0
    # The model instances whose joints the robot moves, in the plant's order: the rail
    # (when the cell has one) and the arm.
    robot: tuple[ModelInstanceIndex, ...] = ()


PEDESTAL_COLOR = np.array([0.3, 0.3, 0.32, 1.0])


def pedestal(cell: RobotCell) -> tuple[RigidTransform, Box] | None:
    """The pedestal drawn under the cell's base (under the whole rail with one), floor to
    base, in W: its pose and box; None when the cell has none."""
    if cell.pedestal_width <= 0.0:
        return None
    floor_z = TableGeometry().floor_height
    x, y, top = cell.base_position
    top -= 0.13 if cell.has_rail else 0.0  # the rail's beam (models/linear_axis.urdf)
    height = top - floor_z
    length = cell.pedestal_length or cell.pedestal_width
    X = RigidTransform(np.array([x, y, floor_z + 0.5 * height]))
    return X, Box(cell.pedestal_width, length, height)


def _load(plant: MultibodyPlant, cell: RobotCell) -> dict[str, ModelInstanceIndex]:
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    instances = {}
    if cell.has_rail:
        (instances["rail"],) = parser.AddModels(str(cell.model_path(cell.rail_model)))
    (instances["arm"],) = parser.AddModels(str(cell.model_path(cell.arm_model)))
    (instances["racket"],) = parser.AddModels(str(cell.model_path(cell.racket_model)))
    (instances["table"],) = parser.AddModels(str(cell.model_path(cell.table_model)))
    weld_models(plant, cell, {f"{key}_model": model for key, model in instances.items()})
    box = pedestal(cell)
    if box is not None and plant.geometry_source_is_registered():
        plant.RegisterVisualGeometry(plant.world_body(), *box, "pedestal", PEDESTAL_COLOR)
    return instances


def _robot(instances: dict[str, ModelInstanceIndex]) -> tuple[ModelInstanceIndex, ...]:
    return tuple(instances[k] for k in ("rail", "arm") if k in instances)


def add_scene(
    builder: DiagramBuilder, time_step: float = 0.0, cell: RobotCell | None = None
) -> Scene:
    """Adds plant + scene graph with the ``cell``'s arm, racket and table to ``builder``
    (finalised); the default cell when ``cell`` is None.

    ``time_step = 0`` gives a continuous plant, which the ball's witness functions need
    (the racket's pose then changes smoothly within an integration step).
    """
    cell = cell or load_cell()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    instances = _load(plant, cell)
    plant.Finalize()
    arm, racket = instances["arm"], instances["racket"]
    return Scene(
        cell=cell,
        plant=plant,
        scene_graph=scene_graph,
        arm=arm,
        racket_model=racket,
        table=instances["table"],
        racket_frame=plant.GetFrameByName(cell.racket_frame, racket),
        flange_frame=plant.GetFrameByName(cell.flange_frame, arm),
        robot=_robot(instances),
    )


def make_arm_plant(
    cell: RobotCell | None = None,
) -> tuple[MultibodyPlant, Frame, tuple[ModelInstanceIndex, ...]]:
    """A finalised stand-alone plant (no scene graph) of the ``cell`` for kinematics; its
    racket frame and the robot's model instances (rail and arm)."""
    cell = cell or load_cell()
    plant = MultibodyPlant(time_step=0.0)
    instances = _load(plant, cell)
    plant.Finalize()
    return plant, plant.GetFrameByName(cell.racket_frame, instances["racket"]), _robot(instances)


class ArmKinematics:
    """Forward kinematics of the racket frame R and the arm's limits, for one cell.

    Works on a plant from :func:`add_scene` (pass its :class:`Scene`) or builds its own
    (:func:`make_arm_plant`). The robot's joints — their names, count and limits — come
    from the plant: every one-degree-of-freedom joint of the rail's (when the cell has
    one) and the arm's model instances, in the plant's order; efforts from the actuators
    on them. Positions q and velocities v are those joints', which are all the plant's.
    """

    def __init__(self, cell: RobotCell | None = None, scene: Scene | None = None):
        if scene is not None:
            cell, plant, frame, robot = scene.cell, scene.plant, scene.racket_frame, scene.robot
        else:
            cell = cell or load_cell()
            plant, frame, robot = make_arm_plant(cell)
        self.cell = cell
        self.plant = plant
        self.racket_frame = frame
        self.robot = robot
        self.context: Context = plant.CreateDefaultContext()
        joints = [plant.get_joint(i) for instance in robot for i in plant.GetJointIndices(instance)]
        joints = [j for j in joints if j.num_positions() == 1]
        if sum(j.num_positions() for j in joints) != plant.num_positions():
            raise CellError(f"cell {cell.label}: only the robot may have joints in the plant")
        joints.sort(key=lambda j: j.position_start())
        if [j.position_start() for j in joints] != list(range(len(joints))):
            raise CellError(f"cell {cell.label}: the robot's joints are not the plant's positions")
        self.joint_names = [j.name() for j in joints]
        self.num_joints = len(joints)
        self.position_lower = np.array([j.position_lower_limits()[0] for j in joints])
        self.position_upper = np.array([j.position_upper_limits()[0] for j in joints])
        self.velocity_limit = np.array([j.velocity_upper_limits()[0] for j in joints])
        self.acceleration_limit = np.array([j.acceleration_upper_limits()[0] for j in joints])
        effort, order = {}, []
        for instance in robot:
            for index in plant.GetJointActuatorIndices(instance):
                actuator = plant.get_joint_actuator(index)
                effort[actuator.joint().name()] = actuator.effort_limit()
                order.append(actuator.joint().name())
        missing = [n for n in self.joint_names if n not in effort]
        if missing:
            raise CellError(f"cell {cell.label}: joints without an actuator: {missing}")
        if order != self.joint_names:
            # The closed loop feeds the plant's whole actuation port in joint order.
            raise CellError(f"cell {cell.label}: actuators {order} not in joint order")
        self.effort_limit = np.array([effort[n] for n in self.joint_names])
        if len(cell.home_q) != self.num_joints:
            raise CellError(
                f"cell {cell.label}: home_q has {len(cell.home_q)} angles for "
                f"{self.num_joints} joints ({', '.join(self.joint_names)})"
            )
        self.home = cell.home
        self.prismatic = np.array([j.type_name() == "prismatic" for j in joints])
        self.hitting_volume = cell.volume()

    def set_state(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        self.plant.SetPositions(self.context, np.asarray(q, dtype=float))
        self.plant.SetVelocities(
            self.context,
            np.zeros(self.num_joints) if v is None else np.asarray(v, dtype=float),
        )

    def racket_pose(self, q: np.ndarray) -> RigidTransform:
        """X_WR: the racket frame in W."""
        self.set_state(q)
        return self.racket_frame.CalcPoseInWorld(self.context)

    def racket_normal(self, q: np.ndarray) -> np.ndarray:
        """The face normal in W (R's z axis)."""
        return self.racket_pose(q).rotation().col(2)

    def racket_velocity(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(v_WR, ω_WR): velocity of R's origin and R's angular velocity, in W."""
        self.set_state(q, v)
        V = self.racket_frame.CalcSpatialVelocityInWorld(self.context)
        return V.translational().copy(), V.rotational().copy()

    def within_position_limits(self, q: np.ndarray, tolerance: float = 1e-9) -> bool:
        return bool(
            np.all(q >= self.position_lower - tolerance)
            and np.all(q <= self.position_upper + tolerance)
        )
