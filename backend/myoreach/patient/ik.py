"""Posture of the arm with the hand on the robot handle: where the patient sits, and the IK.

The patient sits in front of the workspace (toward -y), right shoulder at ``shoulder_xy`` in the
robot base frame, forearm resting on the support plate (kept near horizontal). The inverse
kinematics finds the posture ``q`` (4,) [rad] putting the grip on a point ``(x, y)`` [m] of the
workspace plane, ``hand_drop`` below the shoulder, by damped least squares (scipy).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from myoreach.patient.arm_model import ArmModel, ArmModelError

FloatArray = npt.NDArray[np.float64]

#: Posture the IK starts from and is weakly drawn to [rad]: arm forward, elbow bent.
Q_NOMINAL = np.array([0.0, 0.8, -0.2, 1.5])

#: Lower bound of shoulder abduction in the IK [rad]: the elbow stays clear of the trunk.
IK_MIN_ABDUCTION = -0.26

#: Weight of the pull toward Q_NOMINAL (resolves the redundancy of 4 joints for 3 + 1 goals).
NOMINAL_WEIGHT = 0.07


@dataclass(frozen=True)
class ArmPlacement:
    """Where the patient's working shoulder is relative to the robot.

    Attributes:
        shoulder_xy: Right glenohumeral joint centre in the robot base frame (x, y) [m]. The
            default puts the trunk about 0.3 m in front of the workspace centre (0, -0.525),
            the shoulder 0.10 m right of the midline.
        hand_drop: Height of the shoulder above the handle [m].
        forearm_weight: Weight of the "forearm on the support plate" (horizontal) term.
        side: The affected (working) arm. The model is a right arm; a left arm is its mirror
            image about the patient's midline x = 0 (shoulder at (-shoulder_xy[0],
            shoulder_xy[1])), handled by mirroring x of positions and forces.
    """

    shoulder_xy: tuple[float, float] = (0.10, -0.85)
    hand_drop: float = 0.22
    forearm_weight: float = 0.05
    side: Literal["right", "left"] = "right"

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise ArmModelError(f"side must be 'right' or 'left', got {self.side!r}")

    @property
    def mirror(self) -> float:
        """+1 for the right arm, -1 for the left (sign applied to robot-frame x)."""
        return 1.0 if self.side == "right" else -1.0

    def to_model(self, xy: npt.ArrayLike) -> FloatArray:
        """Robot-frame handle point ``xy`` (2,) [m] -> model-frame grip target (3,) [m]."""
        p = np.asarray(xy, dtype=np.float64)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ArmModelError(f"hand position must be a finite (x, y), got {xy!r}")
        return np.array(
            [
                self.mirror * p[0] - self.shoulder_xy[0],
                p[1] - self.shoulder_xy[1],
                -self.hand_drop,
            ]
        )


@dataclass(frozen=True)
class HandPosture:
    """Result of :func:`solve_hand_posture`.

    Attributes:
        q: Joint angles (4,) [rad].
        position_error: Distance between grip and target [m] (> 0 if out of reach).
    """

    q: FloatArray
    position_error: float


def solve_hand_posture(
    arm: ArmModel,
    xy: npt.ArrayLike,
    placement: ArmPlacement | None = None,
    q0: npt.ArrayLike | None = None,
) -> HandPosture:
    """Posture with the grip on robot-frame point ``xy`` (2,) [m], forearm near horizontal.

    Points out of reach get the closest reachable posture (``position_error`` > 0); trunk
    lean is not modelled.
    """
    pl = placement or ArmPlacement()
    target = pl.to_model(xy)
    lo, hi = arm.joint_range[:, 0].copy(), arm.joint_range[:, 1]
    lo[0] = max(lo[0], IK_MIN_ABDUCTION)

    def residual(q: FloatArray) -> FloatArray:
        err = arm.hand_position(q) - target
        tilt = arm.forearm_direction(q)[2]
        return np.concatenate([err, [pl.forearm_weight * tilt], NOMINAL_WEIGHT * (q - Q_NOMINAL)])

    start = np.clip(Q_NOMINAL if q0 is None else np.asarray(q0, dtype=np.float64), lo, hi)
    sol = least_squares(residual, start, bounds=(lo, hi), xtol=1e-10, ftol=1e-10)
    q = np.asarray(sol.x, dtype=np.float64)
    return HandPosture(q=q, position_error=float(np.linalg.norm(arm.hand_position(q) - target)))
