"""Posture of the arm with the hand on the robot handle: where the patient sits, and the IK.

The patient sits in front of the workspace (toward -y), upright right shoulder at
``shoulder_xy`` in the robot base frame, gripping the vertical handle ``hand_drop`` below the
shoulder with the forearm on the handle's support plate, inclined up toward the hand by
``forearm_incline_deg`` (elbow below the hand). For points far from the shoulder the trunk
leans forward at the hips and turns about its long axis, as a seated person does to reach;
these two trunk angles are part of the IK and cost more than arm motion, so they stay small
where the arm alone reaches. The IK finds the posture ``q`` (4,) [rad] and the trunk angles
putting the grip on a point ``(x, y)`` [m] of the handle plane by bounded least squares
(scipy), with the elbow kept out of the trunk.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import mujoco
import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from myoreach.patient.arm_model import ArmModel, ArmModelError

FloatArray = npt.NDArray[np.float64]

#: Posture the IK starts from and is weakly drawn to [rad]: upper arm hanging slightly out
#: from the side (10 deg abduction) and forward (30 deg flexion), elbow at a right angle.
Q_NOMINAL = np.deg2rad(np.array([10.0, 30.0, 0.0, 90.0]))

#: Weight of the pull toward Q_NOMINAL per joint [1/rad] (resolves the redundancy of the
#: arm's joints): abduction is held most (the elbow stays near the side, as seated people
#: keep it), humeral rotation least (the forearm swings about the upper arm to follow the hand).
NOMINAL_WEIGHT = np.array([0.15, 0.07, 0.05, 0.07])

#: Weight of the hand-on-target residual [1/m]: large, so the grip lands within micrometres.
POSITION_WEIGHT = 300.0

#: Weight of the trunk angles [1/rad]: leaning or turning costs ~4x as much as arm motion.
TRUNK_WEIGHT = 0.3

#: Half-extent of the trunk (thorax) in the model frame [m], grown by the arm's radius: the
#: elbow stays outside this box (model frame, GH-centred): x, y, z ranges.
_TRUNK_BOX = ((-0.34, -0.005), (-0.14, 0.10), (-0.45, 0.05))

#: Weight of the elbow-in-trunk penetration residual [1/m].
_COLLISION_WEIGHT = 30.0


@dataclass(frozen=True)
class ArmPlacement:
    """Where the patient's working shoulder is relative to the robot, and how they sit.

    Attributes:
        shoulder_xy: Right glenohumeral joint centre of the upright trunk in the robot base
            frame (x, y) [m]. The default puts the trunk about 0.3 m in front of the workspace
            centre (0, -0.525), the shoulder 0.10 m right of the workspace midline.
        hand_drop: Height of the upright shoulder above the grip [m] (seated at a table:
            shoulder ~0.28 m above the table top, grip ~0.13 m above it).
        forearm_incline_deg: Elevation of the forearm (elbow to grip) above the horizontal
            [deg]: the support plate carries the forearm with the elbow below the hand.
        forearm_weight: Weight of the forearm-incline term of the IK.
        shoulder_width: Lateral distance of the GH centre from the trunk's long axis [m]
            (half the biacromial breadth less the acromion overhang).
        hip_to_shoulder: Height of the shoulder above the hip joints, the pivot of forward
            lean, when seated upright [m].
        max_lean_deg: Largest forward lean of the trunk at the hips [deg].
        max_twist_deg: Largest axial rotation of the trunk, either way [deg].
        side: The affected (working) arm. The model is a right arm; a left arm is its mirror
            image about the patient's midline x = 0 (shoulder at (-shoulder_xy[0],
            shoulder_xy[1])), handled by mirroring x of positions and forces.
    """

    shoulder_xy: tuple[float, float] = (0.10, -0.85)
    hand_drop: float = 0.15
    forearm_incline_deg: float = 15.0
    forearm_weight: float = 0.3
    shoulder_width: float = 0.17
    hip_to_shoulder: float = 0.55
    max_lean_deg: float = 30.0
    max_twist_deg: float = 30.0
    side: Literal["right", "left"] = "right"

    def __post_init__(self) -> None:
        if self.side not in ("right", "left"):
            raise ArmModelError(f"side must be 'right' or 'left', got {self.side!r}")

    @property
    def mirror(self) -> float:
        """+1 for the right arm, -1 for the left (sign applied to robot-frame x)."""
        return 1.0 if self.side == "right" else -1.0

    def handle_point(self, xy: npt.ArrayLike) -> FloatArray:
        """Robot-frame handle point ``xy`` (2,) [m] -> grip target (3,) [m] in the right-arm
        frame of the upright seat (robot axes, origin at the upright right shoulder)."""
        p = np.asarray(xy, dtype=np.float64)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ArmModelError(f"hand position must be a finite (x, y), got {xy!r}")
        return np.array(
            [self.mirror * p[0] - self.shoulder_xy[0], p[1] - self.shoulder_xy[1], -self.hand_drop]
        )

    def to_model(self, xy: npt.ArrayLike) -> FloatArray:
        """Robot-frame handle point ``xy`` (2,) [m] -> model-frame grip target (3,) [m] with
        the trunk upright (see :meth:`HandPosture.target_model` for the leaning trunk)."""
        return self.handle_point(xy)

    def trunk(self, lean: float, twist: float) -> tuple[FloatArray, FloatArray]:
        """Thorax pose for forward ``lean`` and leftward ``twist`` [rad].

        Returns:
            ``R_seat_model`` (3, 3): the model (thorax) axes in the upright-seat frame, and
            ``p_seat_shoulder`` (3,) [m]: where the shoulder has moved to in that frame.
        """
        cl, sl = np.cos(lean), np.sin(lean)
        ct, st = np.cos(twist), np.sin(twist)
        r_lean = np.array([[1.0, 0.0, 0.0], [0.0, cl, sl], [0.0, -sl, cl]])  # top goes +y
        r_twist = np.array([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]])  # CCW from above
        rot = r_twist @ r_lean
        hip = np.array([-self.shoulder_width, 0.0, -self.hip_to_shoulder])
        return rot, hip + rot @ np.array([self.shoulder_width, 0.0, self.hip_to_shoulder])


def _trunk_rotation_derivatives(lean: float, twist: float) -> tuple[FloatArray, FloatArray]:
    """d(R_seat_model)/d(lean) and d/d(twist) (3, 3) of :meth:`ArmPlacement.trunk`."""
    cl, sl = np.cos(lean), np.sin(lean)
    ct, st = np.cos(twist), np.sin(twist)
    r_lean = np.array([[1.0, 0.0, 0.0], [0.0, cl, sl], [0.0, -sl, cl]])
    r_twist = np.array([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]])
    d_lean = np.array([[0.0, 0.0, 0.0], [0.0, -sl, cl], [0.0, -cl, -sl]])
    d_twist = np.array([[-st, -ct, 0.0], [ct, -st, 0.0], [0.0, 0.0, 0.0]])
    return r_twist @ d_lean, d_twist @ r_lean


@dataclass(frozen=True)
class HandPosture:
    """Result of :func:`solve_hand_posture`.

    Attributes:
        q: Joint angles (4,) [rad].
        position_error: Distance between grip and target [m] (> 0 if out of reach).
        lean: Forward lean of the trunk at the hips [rad].
        twist: Axial rotation of the trunk [rad], + = turned to the left (right shoulder
            forward).
        R_seat_model: Thorax (model) axes in the robot-aligned seat frame (3, 3); maps
            model-frame vectors to robot-frame vectors (of the right arm).
    """

    q: FloatArray
    position_error: float
    lean: float = 0.0
    twist: float = 0.0
    R_seat_model: FloatArray | None = None

    def force_to_model(self, force_xy: npt.ArrayLike) -> FloatArray:
        """Horizontal robot-frame hand force (2,) [N] -> model-frame force (3,) [N]."""
        f = np.asarray(force_xy, dtype=np.float64)
        f3 = np.array([f[0], f[1], 0.0])
        return f3 if self.R_seat_model is None else np.asarray(self.R_seat_model.T @ f3)


def solve_hand_posture(
    arm: ArmModel,
    xy: npt.ArrayLike,
    placement: ArmPlacement | None = None,
    q0: npt.ArrayLike | None = None,
) -> HandPosture:
    """Posture with the grip on robot-frame point ``xy`` (2,) [m] (right-arm coordinates if
    ``placement.side`` is ``"left"``: the point is mirrored first).

    Minimises the arm's distance from ``Q_NOMINAL``, the trunk angles and the forearm's
    deviation from its incline, with the grip on the target (weight ``POSITION_WEIGHT``) and
    the elbow outside the trunk. Points out of reach get the closest posture
    (``position_error`` > 0); every point of the paper's workspace is reached (tested).
    """
    pl = placement or ArmPlacement()
    target = pl.handle_point(xy)
    lo = np.concatenate([arm.joint_range[:, 0], [0.0, -np.deg2rad(pl.max_twist_deg)]])
    hi = np.concatenate(
        [arm.joint_range[:, 1], [np.deg2rad(pl.max_lean_deg), np.deg2rad(pl.max_twist_deg)]]
    )
    sin_incline = np.sin(np.deg2rad(pl.forearm_incline_deg))
    box_lo = np.array([b[0] for b in _TRUNK_BOX])
    box_hi = np.array([b[1] for b in _TRUNK_BOX])
    elbow_body = 2  # humerus = 1, forearm = 2 (its origin is the elbow)

    n_res = 3 + 1 + 4 + 2 + 1

    def evaluate(z: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Residuals (11,) and their analytic Jacobian (11, 6) at z = (q, lean, twist)."""
        q, lean, twist = z[:4], z[4], z[5]
        rot, shoulder = pl.trunk(lean, twist)
        d_rot = _trunk_rotation_derivatives(lean, twist)
        arm.set_posture(q)  # one forward pass: grip, elbow, forearm and their Jacobians
        hand = np.array(arm.data.site_xpos[arm.grip_site])
        elbow = np.array(arm.data.xpos[elbow_body])
        j_hand = np.zeros((3, 4))
        j_elbow = np.zeros((3, 4))
        mujoco.mj_jacSite(arm.model, arm.data, j_hand, None, arm.grip_site)
        mujoco.mj_jacBody(arm.model, arm.data, j_elbow, None, elbow_body)
        lever = np.array([pl.shoulder_width, 0.0, pl.hip_to_shoulder]) + hand
        forearm = hand - elbow
        norm = float(np.linalg.norm(forearm))
        rf = rot @ forearm
        depths = np.concatenate([elbow - box_lo, box_hi - elbow])
        face = int(np.argmin(depths))
        res = np.concatenate(
            [
                POSITION_WEIGHT * (shoulder + rot @ hand - target),
                [pl.forearm_weight * (rf[2] / norm - sin_incline)],
                NOMINAL_WEIGHT * (q - Q_NOMINAL),
                [TRUNK_WEIGHT * lean, TRUNK_WEIGHT * twist],
                [_COLLISION_WEIGHT * max(depths[face], 0.0)],
            ]
        )
        jac = np.zeros((n_res, 6))
        jac[0:3, :4] = POSITION_WEIGHT * rot @ j_hand
        jac[0:3, 4] = POSITION_WEIGHT * d_rot[0] @ lever
        jac[0:3, 5] = POSITION_WEIGHT * d_rot[1] @ lever
        d_forearm = j_hand - j_elbow
        jac[3, :4] = pl.forearm_weight * (
            rot[2] @ d_forearm / norm - rf[2] * (forearm @ d_forearm) / norm**3
        )
        jac[3, 4] = pl.forearm_weight * (d_rot[0] @ forearm)[2] / norm
        jac[3, 5] = pl.forearm_weight * (d_rot[1] @ forearm)[2] / norm
        jac[4:8, :4] = np.diag(NOMINAL_WEIGHT)
        jac[8, 4] = jac[9, 5] = TRUNK_WEIGHT
        if depths[face] > 0.0:
            sign = 1.0 if face < 3 else -1.0
            jac[10, :4] = _COLLISION_WEIGHT * sign * j_elbow[face % 3]
        return res, jac

    cache: dict[str, tuple[FloatArray, tuple[FloatArray, FloatArray]]] = {}

    def cached(z: FloatArray) -> tuple[FloatArray, FloatArray]:
        hit = cache.get("last")
        if hit is None or not np.array_equal(hit[0], z):
            hit = (z.copy(), evaluate(z))
            cache["last"] = hit
        return hit[1]

    start_q = Q_NOMINAL if q0 is None else np.asarray(q0, dtype=np.float64)
    start = np.clip(np.concatenate([start_q, [0.0, 0.0]]), lo, hi)
    sol = least_squares(
        lambda z: cached(z)[0],
        start,
        jac=lambda z: cached(z)[1],
        bounds=(lo, hi),
        xtol=1e-10,
        ftol=1e-12,
        gtol=1e-10,
    )
    z = np.asarray(sol.x, dtype=np.float64)
    rot, shoulder = pl.trunk(z[4], z[5])
    err = float(np.linalg.norm(shoulder + rot @ arm.hand_position(z[:4]) - target))
    return HandPosture(
        q=z[:4], position_error=err, lean=float(z[4]), twist=float(z[5]), R_seat_model=rot
    )
