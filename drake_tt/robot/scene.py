"""The robot's scene: a MultibodyPlant with the arm, its racket and the table.

:func:`add_scene` is the one place where the models are loaded; every program (the arm
optimiser, the closed loop, the replays) builds on it. :class:`ArmKinematics` holds the
racket's forward kinematics and the arm's limits.

The arm stands behind our end of the table (x < 0) on a pedestal, facing +x.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex
from pydrake.systems.framework import Context, DiagramBuilder

ARM_JOINTS = ("joint_a1", "joint_a2", "joint_a3", "joint_a4", "joint_a5", "joint_a6")

# Where the arm's base frame stands in W (m): 0.83 m behind the end line (x = -1.37), on
# a pedestal whose top is 0.25 m below the playing surface, so the shoulder (A2) is
# 0.15 m above the table.
ARM_BASE_POSITION = (-2.2, 0.0, -0.25)

# Joint angles (rad) of the ready pose: the racket's face centre at (-1.65, 0, 0.25) m,
# in the middle of the hitting volume, its normal along +x (towards the opponent), the
# handle pointing sideways. Found by inverse kinematics, rounded to 1e-4 rad.
HOME_Q = np.array([-0.3532, -1.179, 1.6667, -2.2986, -1.5295, -0.5923])


@dataclass(frozen=True)
class HittingVolume:
    """The box (in W, m) where the arm can meet the ball with the face towards +x.

    Behind our end line (x = -1.37 m) and above the table's height; tests sample it and
    check that every point is reachable with the racket's normal along +x.
    """

    x: tuple[float, float] = (-1.85, -1.45)
    y: tuple[float, float] = (-0.55, 0.55)
    z: tuple[float, float] = (0.05, 0.45)

    def contains(self, p: np.ndarray, margin: float = 0.0) -> bool:
        return all(
            lo - margin <= p[i] <= hi + margin
            for i, (lo, hi) in enumerate((self.x, self.y, self.z))
        )

    @property
    def center(self) -> np.ndarray:
        return np.array([np.mean(self.x), np.mean(self.y), np.mean(self.z)])


HITTING_VOLUME = HittingVolume()


def models_dir() -> Path:
    """The folder of the shipped URDFs and their package.xml."""
    return Path(str(resources.files("drake_tt.models")))


@dataclass
class Scene:
    """Handles to what :func:`add_scene` added."""

    plant: MultibodyPlant
    scene_graph: SceneGraph
    arm: ModelInstanceIndex
    racket_model: ModelInstanceIndex
    table: ModelInstanceIndex
    racket_frame: Frame  # frame "racket": origin at the face centre, z = face normal
    flange_frame: Frame  # tool0


def _load(plant: MultibodyPlant) -> tuple[ModelInstanceIndex, ...]:
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(models_dir() / "package.xml"))
    (arm,) = parser.AddModels(str(models_dir() / "kr6_arm.urdf"))
    (racket,) = parser.AddModels(str(models_dir() / "racket.urdf"))
    (table,) = parser.AddModels(str(models_dir() / "table.urdf"))
    world = plant.world_frame()
    X_WBase = RigidTransform(np.array(ARM_BASE_POSITION))
    plant.WeldFrames(world, plant.GetFrameByName("base_link", arm), X_WBase)
    plant.WeldFrames(
        plant.GetFrameByName("tool0", arm), plant.GetFrameByName("racket_handle", racket)
    )
    plant.WeldFrames(world, plant.GetFrameByName("table", table))
    # The pedestal under the base, from the floor (z = -0.76) up to the base.
    floor_z = -0.76
    height = ARM_BASE_POSITION[2] - floor_z
    pedestal = RigidTransform(
        np.array([ARM_BASE_POSITION[0], ARM_BASE_POSITION[1], floor_z + 0.5 * height])
    )
    if plant.geometry_source_is_registered():
        plant.RegisterVisualGeometry(
            plant.world_body(),
            pedestal,
            Box(0.35, 0.35, height),
            "pedestal",
            np.array([0.3, 0.3, 0.32, 1.0]),
        )
    return arm, racket, table


def add_scene(builder: DiagramBuilder, time_step: float = 0.0) -> Scene:
    """Adds plant + scene graph with arm, racket and table to ``builder`` (finalised).

    ``time_step = 0`` gives a continuous plant, which the ball's witness functions need
    (the racket's pose then changes smoothly within an integration step).
    """
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
    arm, racket, table = _load(plant)
    plant.Finalize()
    return Scene(
        plant=plant,
        scene_graph=scene_graph,
        arm=arm,
        racket_model=racket,
        table=table,
        racket_frame=plant.GetFrameByName("racket", racket),
        flange_frame=plant.GetFrameByName("tool0", arm),
    )


def make_arm_plant() -> tuple[MultibodyPlant, Frame]:
    """A finalised stand-alone plant (no scene graph) for kinematics; and its racket frame."""
    plant = MultibodyPlant(time_step=0.0)
    _, racket, _ = _load(plant)
    plant.Finalize()
    return plant, plant.GetFrameByName("racket", racket)


class ArmKinematics:
    """Forward kinematics of the racket frame R and the arm's limits.

    Works on a plant from :func:`add_scene` or :func:`make_arm_plant`. Positions q and
    velocities v are the six arm joints (A1..A6), in the plant's order.
    """

    def __init__(self, plant: MultibodyPlant | None = None, racket_frame: Frame | None = None):
        if plant is None:
            plant, racket_frame = make_arm_plant()
        self.plant = plant
        self.racket_frame = racket_frame
        self.context: Context = plant.CreateDefaultContext()
        joints = [plant.GetJointByName(name) for name in ARM_JOINTS]
        self.joint_names = list(ARM_JOINTS)
        self.position_lower = np.array([j.position_lower_limits()[0] for j in joints])
        self.position_upper = np.array([j.position_upper_limits()[0] for j in joints])
        self.velocity_limit = np.array([j.velocity_upper_limits()[0] for j in joints])
        self.acceleration_limit = np.array([j.acceleration_upper_limits()[0] for j in joints])
        self.effort_limit = np.array(
            [plant.GetJointActuatorByName(f"motor_a{i}").effort_limit() for i in range(1, 7)]
        )

    def set_state(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        self.plant.SetPositions(self.context, np.asarray(q, dtype=float))
        self.plant.SetVelocities(
            self.context, np.zeros(6) if v is None else np.asarray(v, dtype=float)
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
