"""The MuJoCo arm model (``arm.xml``): loading, muscle calibration, moment arms, hand Jacobian.

The model's world frame has the robot base frame's axes (x right, y forward, z up) and its
origin at the right glenohumeral joint centre. Generalised coordinates ``q`` (4,) [rad] are
``JOINT_NAMES`` in order; muscle actuators are ``MUSCLE_NAMES`` in order: one per recorded
channel (``myoreach.channels.CHANNEL_NAMES``) first, then ``EXTRA_MUSCLES``. A channel's
activation is ``channel_matrix @ actuator activations`` (most channels are their actuator; the
triceps channel mixes its heads).
"""

from __future__ import annotations

import itertools
from functools import cache
from importlib import resources
from typing import Final

import mujoco
import numpy as np
import numpy.typing as npt

from myoreach.channels import CHANNEL_NAMES

FloatArray = npt.NDArray[np.float64]

JOINT_NAMES: Final[tuple[str, ...]] = (
    "shoulder_abduction",
    "shoulder_flexion",
    "shoulder_rotation",
    "elbow_flexion",
)

#: Actuators beyond the one per channel: shoulder muscles that act but are not recorded (the
#: rotator cuff's subscapularis and teres minor, teres major; Holzbaur et al. 2005 SUBSC,
#: TMIN, TMAJ) and the triceps' lateral + medial heads (TRIlat + TRImed), which the triceps
#: channel records with the long head (actuator ``triceps_brachii``).
EXTRA_MUSCLES: Final[tuple[str, ...]] = (
    "subscapularis",
    "teres_major",
    "teres_minor",
    "triceps_lateral_medial",
)

#: All muscle actuators of the model, in order: one per channel, then ``EXTRA_MUSCLES``.
MUSCLE_NAMES: Final[tuple[str, ...]] = CHANNEL_NAMES + EXTRA_MUSCLES

#: Channels recording several actuators: channel -> {actuator: weight}, weights = share of the
#: muscle's maximum isometric force (Holzbaur 2005: TRIlong 798.5 N of 2047.1 N). Every other
#: channel is its own actuator.
CHANNEL_COMPARTMENTS: Final[dict[str, dict[str, float]]] = {
    "triceps_brachii": {
        "triceps_brachii": 798.5 / 2047.1,
        "triceps_lateral_medial": 1248.6 / 2047.1,
    },
}

#: Optimal fibre length of each muscle [m] (Holzbaur et al. 2005, Table 2; long heads for
#: multi-head muscles). The loader makes MuJoCo's derived L0 equal these values.
MUSCLE_L0: Final[dict[str, float]] = {
    "latissimus_dorsi": 0.255,
    "supraspinatus": 0.068,
    "infraspinatus": 0.076,
    "triceps_brachii": 0.134,
    "biceps_brachii": 0.116,
    "anterior_deltoid": 0.098,
    "posterior_deltoid": 0.137,
    "pectoralis_major": 0.140,
    "brachialis": 0.086,
    "brachioradialis": 0.173,
    "middle_deltoid": 0.108,
    "subscapularis": 0.0873,
    "teres_major": 0.162,
    "teres_minor": 0.0741,
    "triceps_lateral_medial": 0.114,
}

#: Functional joint ranges [deg] over which the muscle length ranges are computed.
_FUNCTIONAL_RANGE_DEG: Final[tuple[tuple[float, float], ...]] = (
    (-20.0, 120.0),
    (-40.0, 140.0),
    (-60.0, 60.0),
    (0.0, 140.0),
)


#: Posture [deg] (``JOINT_NAMES`` order) at which a muscle's fibres are at optimal length, for
#: muscles whose optimum is not the middle of their length range over ``_FUNCTIONAL_RANGE_DEG``
#: (the default, which is what tendon slack lengths chosen "for peak force at mid-range"
#: give). The supraspinatus shortens by ~0.4 L0 per radian of abduction (moment arm 2.5 cm,
#: L0 6.8 cm), and its length range is dominated by the shallow adduction-extension corner of
#: the grid, which put its optimum at 20 deg abduction and left it at 0.3 F0 at 90 deg. Its
#: optimum is placed at 60 deg abduction, mid-elevation, where its synergist the middle
#: deltoid also peaks; the supraspinatus then keeps ~0.9 F0 over 20-90 deg, in line with its
#: roughly constant share of abduction torque in nerve-block studies (Howell et al. 1986).
MUSCLE_OPTIMUM_POSTURE_DEG: Final[dict[str, tuple[float, float, float, float]]] = {
    "supraspinatus": (60.0, 0.0, 0.0, 0.0),
}


class ArmModelError(ValueError):
    """The arm model is inconsistent or was given a bad posture."""


class ArmModel:
    """The compiled arm: a MuJoCo model with calibrated muscles and helpers around it.

    Attributes:
        model: The compiled ``mujoco.MjModel`` (muscle ranges calibrated, see ``arm.xml``).
        data: A ``mujoco.MjData`` used by the helper methods (not thread-safe).
    """

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        names = tuple(
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(model.nu)
        )
        if names != MUSCLE_NAMES:
            raise ArmModelError(f"actuators {names} are not MUSCLE_NAMES {MUSCLE_NAMES}")
        if not np.array_equal(model.actuator_trnid[:, 0], np.arange(model.nu)):
            raise ArmModelError("actuator i must drive tendon i (tendons in actuator order)")
        joints = tuple(
            mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, i) for i in range(model.njnt)
        )
        if joints != JOINT_NAMES:
            raise ArmModelError(f"joints {joints} are not {JOINT_NAMES}")
        self.grip_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "grip")
        self.load_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "load")
        self.joint_range = np.array(model.jnt_range, dtype=np.float64)
        self._calibrate_muscles()

    @property
    def nv(self) -> int:
        """Number of degrees of freedom (4)."""
        return int(self.model.nv)

    @property
    def n_muscles(self) -> int:
        """Number of muscle actuators (15), ``MUSCLE_NAMES``."""
        return int(self.model.nu)

    @property
    def n_channels(self) -> int:
        """Number of recorded channels (11)."""
        return len(CHANNEL_NAMES)

    @property
    def channel_matrix(self) -> FloatArray:
        """(11, 15) map from actuator activations to channel activations (rows sum to 1)."""
        mat = np.zeros((self.n_channels, self.n_muscles))
        for c, name in enumerate(CHANNEL_NAMES):
            for actuator, w in CHANNEL_COMPARTMENTS.get(name, {name: 1.0}).items():
                mat[c, MUSCLE_NAMES.index(actuator)] = w
        return mat

    @property
    def max_isometric_force(self) -> FloatArray:
        """Maximum isometric force of each muscle (15,) [N], ``MUSCLE_NAMES`` order."""
        return np.array(self.model.actuator_gainprm[:, 2], dtype=np.float64)

    @property
    def optimal_fibre_length(self) -> FloatArray:
        """MuJoCo's derived optimal fibre length L0 of each muscle (15,) [m]."""
        lr = self.model.actuator_lengthrange
        rng = self.model.actuator_gainprm[:, :2]
        return np.asarray((lr[:, 1] - lr[:, 0]) / (rng[:, 1] - rng[:, 0]), dtype=np.float64)

    def _calibrate_muscles(self) -> None:
        """Set each muscle's length range and operating range so that L0 = ``MUSCLE_L0``."""
        grid = [np.deg2rad(np.linspace(lo, hi, 6)) for lo, hi in _FUNCTIONAL_RANGE_DEG]
        lengths = np.array([self.tendon_lengths(np.array(q)) for q in itertools.product(*grid)])
        lo, hi = lengths.min(axis=0), lengths.max(axis=0)
        for i, name in enumerate(MUSCLE_NAMES):
            l0 = MUSCLE_L0[name]
            delta = (hi[i] - lo[i]) / l0
            r0 = 1.0 - delta / 2.0
            if name in MUSCLE_OPTIMUM_POSTURE_DEG:
                l_opt = self.tendon_lengths(np.deg2rad(MUSCLE_OPTIMUM_POSTURE_DEG[name]))[i]
                r0 = 1.0 - (l_opt - lo[i]) / l0
            r1 = r0 + delta
            self.model.actuator_lengthrange[i] = (lo[i], hi[i])
            self.model.actuator_gainprm[i, 0:2] = (r0, r1)
            # widen the force-length curve's support when the excursion is large (biarticular)
            self.model.actuator_gainprm[i, 4] = max(0.05, min(0.5, r0 - 0.3))
            self.model.actuator_gainprm[i, 5] = max(1.6, r1 + 0.3)
            # no passive fibre force: this simplified model has no ligaments or capsule to
            # balance it, so passive tension would only add spurious torques
            self.model.actuator_gainprm[i, 7] = 0.0
            self.model.actuator_biasprm[i, :9] = self.model.actuator_gainprm[i, :9]

    def _check_q(self, q: npt.ArrayLike) -> FloatArray:
        arr = np.asarray(q, dtype=np.float64)
        if arr.shape != (self.nv,) or not np.all(np.isfinite(arr)):
            raise ArmModelError(f"q must be a finite ({self.nv},) array, got {arr!r}")
        return arr

    def set_posture(self, q: npt.ArrayLike, qdot: npt.ArrayLike | None = None) -> None:
        """Put the model in posture ``q`` (4,) [rad] with velocity ``qdot`` (4,) [rad/s]."""
        self.data.qpos[:] = self._check_q(q)
        self.data.qvel[:] = 0.0 if qdot is None else np.asarray(qdot, dtype=np.float64)
        mujoco.mj_fwdPosition(self.model, self.data)
        mujoco.mj_fwdVelocity(self.model, self.data)

    def tendon_lengths(self, q: npt.ArrayLike) -> FloatArray:
        """Muscle-tendon path lengths (15,) [m] at posture ``q`` (4,) [rad]."""
        self.set_posture(q)
        return np.array(self.data.ten_length, dtype=np.float64)

    def moment_arms(self, q: npt.ArrayLike) -> FloatArray:
        """Moment arms (15, 4) [m] (or [m/rad]): joint torque per newton of muscle tension.

        Positive entries mean that the muscle's pull turns the joint in its positive direction
        (see ``arm.xml``). Computed as minus the tendon Jacobian, d(length)/dq.
        """
        self.set_posture(q)
        jac = np.zeros((self.model.ntendon, self.nv))
        mujoco.mju_sparse2dense(
            jac,
            self.data.ten_J,
            self.model.ten_J_rownnz,
            self.model.ten_J_rowadr,
            self.model.ten_J_colind,
        )
        return -jac

    def muscle_forces(
        self, q: npt.ArrayLike, qdot: npt.ArrayLike | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Active force capacity and passive force of each muscle (15,), (15,) [N], >= 0.

        Tension of muscle i = ``active[i] * a_i + passive[i]`` at posture ``q`` and joint
        velocity ``qdot``, from MuJoCo's force-length-velocity curves.
        """
        self.set_posture(q, qdot)
        self.data.act[:] = 1.0
        mujoco.mj_fwdActuation(self.model, self.data)
        full = -np.array(self.data.actuator_force, dtype=np.float64)
        self.data.act[:] = 0.0
        mujoco.mj_fwdActuation(self.model, self.data)
        passive = -np.array(self.data.actuator_force, dtype=np.float64)
        return full - passive, passive

    def hand_position(self, q: npt.ArrayLike) -> FloatArray:
        """Grip position (3,) [m] in the model frame (GH-centred, robot axes)."""
        self.set_posture(q)
        return np.array(self.data.site_xpos[self.grip_site], dtype=np.float64)

    def forearm_direction(self, q: npt.ArrayLike) -> FloatArray:
        """Unit vector (3,) from elbow to grip in the model frame."""
        self.set_posture(q)
        fid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "forearm")
        v = self.data.site_xpos[self.grip_site] - self.data.xpos[fid]
        return np.asarray(v / np.linalg.norm(v), dtype=np.float64)

    def hand_jacobian(self, q: npt.ArrayLike) -> FloatArray:
        """Translational Jacobian of the grip (3, 4) [m/rad]."""
        self.set_posture(q)
        jacp = np.zeros((3, self.nv))
        mujoco.mj_jacSite(self.model, self.data, jacp, None, self.grip_site)
        return jacp

    def inverse_dynamics(
        self, q: npt.ArrayLike, qdot: npt.ArrayLike, qacc: npt.ArrayLike, load_kg: float
    ) -> FloatArray:
        """Joint torques (4,) [N m] needed for motion (q, qdot, qacc) holding ``load_kg`` [kg]."""
        if not np.isfinite(load_kg) or load_kg < 0:
            raise ArmModelError(f"load must be >= 0 kg, got {load_kg}")
        self.model.body_mass[self.load_body] = max(load_kg, 1e-6)
        self.data.qpos[:] = self._check_q(q)
        self.data.qvel[:] = np.asarray(qdot, dtype=np.float64)
        self.data.qacc[:] = np.asarray(qacc, dtype=np.float64)
        mujoco.mj_inverse(self.model, self.data)
        return np.array(self.data.qfrc_inverse, dtype=np.float64)


@cache
def arm_xml_text() -> str:
    """The text of the packaged ``arm.xml``."""
    return resources.files("myoreach.patient").joinpath("arm.xml").read_text(encoding="utf-8")


def load_arm_model() -> ArmModel:
    """Compile ``arm.xml`` (shipped with the package) and calibrate its muscles (~50 ms)."""
    return ArmModel(mujoco.MjModel.from_xml_string(arm_xml_text()))
