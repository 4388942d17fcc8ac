"""The racket as the ball simulator sees it: its state vector and a racket that moves at
constant velocity."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.math import RotationMatrix
from pydrake.systems.framework import BasicVector, LeafSystem

RACKET_STATE_SIZE = 13


@dataclass(frozen=True)
class RacketState:
    """Pose and velocity of the racket frame R (origin at the blade's centre, z = face normal).

    Vector layout (the simulator's ``racket_state`` input port, 13 values):
    [p_WR (3, m), quaternion of R_WR (w, x, y, z), v_WR (3, m/s), ω_WR (3, rad/s)].
    """

    position: np.ndarray  # p_WR, m
    rotation: np.ndarray  # R_WR, 3x3
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # v_WR, m/s
    angular_velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))  # ω_WR, rad/s

    @property
    def normal(self) -> np.ndarray:
        """The face normal, R_WR's z axis."""
        return np.asarray(self.rotation)[:, 2]

    def point_velocity(self, point: np.ndarray) -> np.ndarray:
        """World velocity of the racket's material point at ``point`` (m/s)."""
        return self.velocity + np.cross(self.angular_velocity, point - self.position)

    def as_vector(self) -> np.ndarray:
        q = RotationMatrix(np.asarray(self.rotation, dtype=float)).ToQuaternion()
        return np.concatenate(
            [self.position, [q.w(), q.x(), q.y(), q.z()], self.velocity, self.angular_velocity]
        )

    @staticmethod
    def face_of(vector: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The blade's centre and face normal of a racket-state vector, without building
        the whole state (the guard evaluates them at every integrator step)."""
        w, x, y, z = vector[3:7]
        s = 2.0 / (w * w + x * x + y * y + z * z)
        normal = np.array([s * (x * z + w * y), s * (y * z - w * x), 1.0 - s * (x * x + y * y)])
        return np.asarray(vector[0:3], dtype=float), normal

    @staticmethod
    def from_vector(vector: np.ndarray) -> RacketState:
        # The unit quaternion's rotation matrix, written out: the simulator's racket guard
        # converts the racket's state on every evaluation, and Drake's
        # RotationMatrix(Quaternion(...)) costs several times this (equal to 1e-15, tested).
        q = np.asarray(vector[3:7], dtype=float)
        w, x, y, z = q / math.sqrt(float(q @ q))
        rotation = np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
            ]
        )
        return RacketState(
            position=np.array(vector[0:3]),
            rotation=rotation,
            velocity=np.array(vector[7:10]),
            angular_velocity=np.array(vector[10:13]),
        )


class ConstantVelocityRacket(LeafSystem):
    """A racket that moves at constant velocity without turning (report Fig. 7).

    Output port ``racket_state`` (13): the :class:`RacketState` at time t, with its
    position p_WR(t) = p_WR(0) + v_WR t.
    """

    def __init__(self, racket: RacketState):
        super().__init__()
        self._racket = racket
        self._start = racket.as_vector()
        self.DeclareVectorOutputPort(
            "racket_state",
            BasicVector(RACKET_STATE_SIZE),
            self._CalcRacketState,
            prerequisites_of_calc={self.time_ticket()},
        )

    def _CalcRacketState(self, context, output):
        vector = self._start.copy()
        vector[0:3] += context.get_time() * self._racket.velocity
        output.SetFromVector(vector)
