"""The UR5 rehabilitation station: URDF from ``example-robot-data``, Pinocchio and MuJoCo models.

Pinocchio loads the UR5 URDF installed by the ``example-robot-data`` package (no network). The
MuJoCo model is generated at run time from Pinocchio's joint placements, inertias and the
URDF's collision meshes (STL), so both simulators share exactly the URDF's kinematics. The
station adds what a rehabilitation robot has:

- a table whose top lies ``TABLE_CLEARANCE`` below the handle's grip point,
- a vertical handle hanging from the flange (``tool0``), its grip ``HANDLE_LENGTH`` below it,
- a 6-axis force/torque sensor between the flange and the handle (site ``ft_site``),
- joint actuators with UR ``speedj`` semantics: per joint, an ``intvelocity`` actuator
  integrates the commanded joint speed [rad/s] into a position set point held by a stiff
  servo, and a ``velocity`` actuator with the same command adds speed feedback, so the joint
  tracks the commanded speed without lag and zero speed holds position (no drift); ``ctrl``
  has 12 entries, the 6 speeds twice. The joint torque is clamped to the URDF effort limit.
  The acceleration limit is applied by the safety layer before the command is sent.

Frames: the robot base frame is the world frame, z up; the workspace centre lies at
``(0, -0.525)`` in it (see :data:`WORKSPACE_CENTER`).
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

URDF_NAME = "ur5_robot.urdf"
JOINT_NAMES = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
N_JOINTS = 6

WORKSPACE_CENTER = np.array([0.0, -0.525])
"""Centre of the 0.6 m x 0.3 m training workspace in the robot base frame, (x, y) [m]."""
WORKSPACE_SIZE = np.array([0.6, 0.3])
"""Workspace extent along x and y [m]."""

HANDLE_LENGTH = 0.10
"""Distance from the flange (``tool0``) to the grip point along the tool z axis [m]."""
HANDLE_MASS = 0.3
"""Mass of the handle below the F/T sensor [kg]."""
HANDLE_HEIGHT = 0.05
"""Height of the grip point above the robot base plane [m] (chosen in ``docs/robot.md``)."""
TABLE_CLEARANCE = 0.12
"""Table top lies this far below the grip point [m]."""

HANDLE_FRAME = "handle_grip"
"""Pinocchio frame / MuJoCo site at the grip point, orientation of ``tool0``."""

_JOINT_AXES = {"RX": "1 0 0", "RY": "0 1 0", "RZ": "0 0 1"}
# Servo gains of the speedj actuators: position gain [N m/rad] on the integrated speed set
# point and velocity gain [N m s/rad] on the speed error. For the joint inertias at the home
# configuration the speed loop has ~280 rad/s bandwidth and the set-point loop ~8 rad/s:
# speed overshoot after an acceleration ramp stays below 0.5 %.
SERVO_KP = (3000.0, 4000.0, 2000.0, 750.0, 750.0, 250.0)
SERVO_KV = (400.0, 540.0, 260.0, 90.0, 90.0, 30.0)


class ModelFilesError(RuntimeError):
    """The UR5 description of ``example-robot-data`` cannot be found."""


def ur5_urdf_path() -> Path:
    """Path of the UR5 URDF installed by ``example-robot-data``."""
    try:
        files = importlib.metadata.files("example-robot-data") or []
    except importlib.metadata.PackageNotFoundError as exc:
        raise ModelFilesError("package example-robot-data is not installed") from exc
    for f in files:
        if str(f).endswith(f"ur_description/urdf/{URDF_NAME}"):
            return Path(str(f.locate()))
    raise ModelFilesError(f"{URDF_NAME} not found in example-robot-data")


def package_root() -> Path:
    """Folder that contains ``example-robot-data/`` (resolves ``package://`` mesh paths)."""
    return ur5_urdf_path().parents[4]


@dataclass(frozen=True)
class PinocchioRobot:
    """Pinocchio model of the UR5 with the handle's grip frame added."""

    model: pin.Model
    collision: pin.GeometryModel
    handle_frame_id: int


def _handle_placement(model: pin.Model) -> pin.SE3:
    """Placement of the grip point in the wrist-3 joint frame."""
    tool0 = model.frames[model.getFrameId("tool0")].placement
    return tool0 * pin.SE3(np.eye(3), np.array([0.0, 0.0, HANDLE_LENGTH]))


@lru_cache(maxsize=1)
def load_pinocchio() -> PinocchioRobot:
    """Load the UR5 URDF into Pinocchio and add the :data:`HANDLE_FRAME` frame."""
    urdf = ur5_urdf_path()
    model, collision, _visual = pin.buildModelsFromUrdf(
        str(urdf), package_dirs=[str(package_root())]
    )
    tool0_id = model.getFrameId("tool0")
    joint_id = model.frames[tool0_id].parentJoint
    frame = pin.Frame(
        HANDLE_FRAME, joint_id, tool0_id, _handle_placement(model), pin.FrameType.OP_FRAME
    )
    fid = model.addFrame(frame)
    return PinocchioRobot(model=model, collision=collision, handle_frame_id=fid)


def _fmt(v: np.ndarray) -> str:
    return " ".join(f"{x:.17g}" for x in np.asarray(v, dtype=float).ravel())


def _quat(rot: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) of a rotation matrix."""
    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(rot, dtype=float).ravel())
    return q


def _body_xml(robot: PinocchioRobot, joint_id: int, indent: str) -> str:
    """MJCF of the body of ``joint_id`` and its subtree (URDF link frame = joint frame)."""
    model = robot.model
    placement = model.jointPlacements[joint_id]
    name = model.names[joint_id]
    axis = _JOINT_AXES[model.joints[joint_id].shortname()[-2:]]
    inertia = model.inertias[joint_id]
    lines = [
        f'{indent}<body name="{name}_body" pos="{_fmt(placement.translation)}" '
        f'quat="{_fmt(_quat(placement.rotation))}" gravcomp="1">',
        f'{indent}  <joint name="{name}" axis="{axis}" range="{_fmt(_range(model, joint_id))}" '
        f'damping="2" armature="0.1" actuatorfrcrange="{_effort(model, joint_id)}"/>',
        f'{indent}  <inertial pos="{_fmt(inertia.lever)}" mass="{inertia.mass:.17g}" '
        f'fullinertia="{_fmt(_full_inertia(inertia.inertia))}"/>',
    ]
    for gi, geom in enumerate(robot.collision.geometryObjects):
        if geom.parentJoint != joint_id or not str(geom.meshPath).endswith(".stl"):
            continue
        lines.append(
            f'{indent}  <geom type="mesh" mesh="mesh{gi}" pos="{_fmt(geom.placement.translation)}"'
            f' quat="{_fmt(_quat(geom.placement.rotation))}" class="robot"/>'
        )
    children = [j for j in range(1, model.njoints) if model.parents[j] == joint_id]
    for child in children:
        lines.append(_body_xml(robot, child, indent + "  "))
    if not children:
        lines.append(_handle_xml(robot, indent + "  "))
    lines.append(f"{indent}</body>")
    return "\n".join(lines)


def _range(model: pin.Model, joint_id: int) -> np.ndarray:
    iq = model.joints[joint_id].idx_q
    return np.array([model.lowerPositionLimit[iq], model.upperPositionLimit[iq]])


def _effort(model: pin.Model, joint_id: int) -> str:
    effort = model.effortLimit[model.joints[joint_id].idx_v]
    return f"{-effort:.6g} {effort:.6g}"


def _full_inertia(inertia: np.ndarray) -> np.ndarray:
    """MJCF ``fullinertia`` order: Ixx Iyy Izz Ixy Ixz Iyz; a floor keeps it positive."""
    inertia = np.asarray(inertia) + np.eye(3) * 1e-6
    return np.array(
        [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    )


def _handle_xml(robot: PinocchioRobot, indent: str) -> str:
    """Handle body hanging from ``tool0``; the F/T site is at the flange face."""
    model = robot.model
    tool0 = model.frames[model.getFrameId("tool0")].placement
    half = HANDLE_LENGTH / 2.0
    return "\n".join(
        [
            f'{indent}<body name="handle" pos="{_fmt(tool0.translation)}" '
            f'quat="{_fmt(_quat(tool0.rotation))}">',
            f'{indent}  <site name="ft_site" size="0.01"/>',
            f'{indent}  <inertial pos="0 0 {half:.17g}" mass="{HANDLE_MASS}" '
            f'diaginertia="3e-4 3e-4 5e-5"/>',
            f'{indent}  <geom type="capsule" fromto="0 0 0.01 0 0 {HANDLE_LENGTH:.17g}" '
            f'size="0.018" class="handle"/>',
            f'{indent}  <site name="{HANDLE_FRAME}" pos="0 0 {HANDLE_LENGTH:.17g}" size="0.012"/>',
            f"{indent}</body>",
        ]
    )


def build_mjcf(robot: PinocchioRobot | None = None) -> str:
    """MJCF text of the station: table, UR5 (URDF kinematics), handle, F/T sensor, actuators.

    The physics step is 2 ms (500 Hz, the controller rate). Robot geoms collide with the
    table, not with each other.
    """
    robot = robot or load_pinocchio()
    model = robot.model
    meshes = "\n".join(
        f'    <mesh name="mesh{gi}" file="{g.meshPath}" scale="{_fmt(g.meshScale)}"/>'
        for gi, g in enumerate(robot.collision.geometryObjects)
        if str(g.meshPath).endswith(".stl")
    )
    base_geoms = "\n".join(
        f'    <geom type="mesh" mesh="mesh{gi}" class="robot"/>'
        for gi, g in enumerate(robot.collision.geometryObjects)
        if g.parentJoint == 0 and str(g.meshPath).endswith(".stl")
    )
    table_z = HANDLE_HEIGHT - TABLE_CLEARANCE
    first = next(j for j in range(1, model.njoints) if model.parents[j] == 0)
    ctrlrange = [f"{-v:.6g} {v:.6g}" for v in model.velocityLimit]
    actuators = "\n".join(
        [
            f'    <intvelocity name="{name}_setpoint" joint="{name}" kp="{SERVO_KP[i]}" '
            f'actrange="{_fmt(_range(model, i + 1))}" ctrlrange="{ctrlrange[i]}"/>'
            for i, name in enumerate(JOINT_NAMES)
        ]
        + [
            f'    <velocity name="{name}_speed" joint="{name}" kv="{SERVO_KV[i]}" '
            f'ctrlrange="{ctrlrange[i]}"/>'
            for i, name in enumerate(JOINT_NAMES)
        ]
    )
    cx, cy = WORKSPACE_CENTER
    sx, sy = WORKSPACE_SIZE / 2.0 + 0.1
    return f"""<mujoco model="myoreach_ur5_station">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast"/>
  <default>
    <default class="robot"><geom contype="1" conaffinity="2" group="1"/></default>
    <default class="handle"><geom contype="0" conaffinity="0" group="1" mass="0"/></default>
  </default>
  <asset>
{meshes}
  </asset>
  <worldbody>
    <geom name="table" type="box" pos="{cx} {cy} {table_z - 0.02:.6g}" size="{sx} {sy} 0.02"
          contype="2" conaffinity="1" rgba="0.7 0.6 0.5 1"/>
{base_geoms}
{_body_xml(robot, first, "    ")}
  </worldbody>
  <actuator>
{actuators}
  </actuator>
  <sensor>
    <force name="ft_force" site="ft_site"/>
    <torque name="ft_torque" site="ft_site"/>
  </sensor>
</mujoco>
"""


def build_mujoco(robot: PinocchioRobot | None = None) -> mujoco.MjModel:
    """Compile the station's MJCF (:func:`build_mjcf`) into a MuJoCo model."""
    return mujoco.MjModel.from_xml_string(build_mjcf(robot))
