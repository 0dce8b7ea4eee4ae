"""``RobotStation``: MuJoCo UR5 + controller + safety + simulated hand, no transport.

Time is supplied by the caller (a simulated clock): :meth:`RobotStation.step` advances one
500 Hz control period, :meth:`RobotStation.step_until` to a given station time. Headless runs
and tests go as fast as the CPU allows; a live process calls ``step_until(now)`` in real time.
Given the same seed and the same command sequence the run is bit-for-bit deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np
import scipy.signal

from myoreach_sim.controller import ControllerConfig, ForceVelocityController, Mode
from myoreach_sim.hand import HandConfig, SimulatedHand
from myoreach_sim.kinematics import HandleKinematics
from myoreach_sim.safety import (
    LIMIT_ESTOP,
    LIMIT_FORCE,
    LIMIT_HOLD,
    LIMIT_STALE_INTENT,
    LimitedCommand,
    SafetyConfig,
    SafetyLimiter,
)
from myoreach_sim.state import RobotState
from myoreach_sim.ur5_model import (
    HANDLE_FRAME,
    HANDLE_HEIGHT,
    HANDLE_LENGTH,
    HANDLE_MASS,
    WORKSPACE_CENTER,
    build_mujoco,
    load_pinocchio,
)

GRAVITY = 9.81
CONTROL_DT = 0.002
"""Control period [s] (500 Hz); the MuJoCo step has the same length."""
HOME_SEED_Q = np.array([-np.pi / 2, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0])
"""Elbow-up, wrist-down seed of the inverse kinematics [rad]."""
SETTLE_STEPS = 250
"""Physics steps (0.5 s) run at construction so the arm starts settled under the handle load."""
FUTURE_STAMP_TOLERANCE = 1.0
"""Intent stamps up to this far after the station clock are accepted (as "now") [s]."""
HANDLE_ROTATION = np.diag([-1.0, 1.0, -1.0])
"""Upright handle: tool z axis pointing down, tool x along -x of the base."""


#: Handle speed below which the arm counts as at rest [m/s].
REST_SPEED = 1e-3
#: Speed of a :meth:`RobotStation.move_to` motion [m/s] (well under the 0.25 m/s limit).
MOVE_SPEED = 0.1
#: Gain of the move's position servo [1/s]: speed toward the target per metre of distance.
MOVE_GAIN = 3.0
#: A move ends within this distance of its target, at rest [m].
MOVE_TOLERANCE = 0.001
#: Name of the move in the robot state's limits.
LIMIT_MOVE = "move_to"


class InvalidCommandError(ValueError):
    """A command was rejected (out of range, NaN, wrong type); the station is unchanged."""


@dataclass(frozen=True)
class StationConfig:
    """Everything that configures a station (SI units)."""

    mode: Mode = Mode.OPEN_LOOP
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    hand: HandConfig = field(default_factory=HandConfig)
    start_xy: tuple[float, float] = (float(WORKSPACE_CENTER[0]), float(WORKSPACE_CENTER[1]))
    """Initial handle position [m]."""
    seed: int = 0
    """Seed of the F/T sensor noise."""
    ft_noise: float = 0.05
    """Standard deviation of the F/T force noise [N]."""
    ft_cutoff: float = 30.0
    """Cut-off of the first-order Butterworth low-pass on the F/T force [Hz]."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "mode", Mode(self.mode))
        start = np.asarray(self.start_xy, dtype=float)
        if start.shape != (2,) or not self.safety.workspace.contains(start):
            raise ValueError(f"start_xy {self.start_xy} must be a point inside the workspace")
        if not (math.isfinite(self.ft_noise) and self.ft_noise >= 0.0):
            raise ValueError(f"ft_noise must be >= 0 N, got {self.ft_noise}")
        if not (math.isfinite(self.ft_cutoff) and 0.0 < self.ft_cutoff < 0.5 / CONTROL_DT):
            raise ValueError(f"ft_cutoff must be in (0, 250) Hz, got {self.ft_cutoff}")


class RobotStation:
    """The robot side of one training station."""

    def __init__(self, config: StationConfig | None = None) -> None:
        self.config = config or StationConfig()
        cfg = self.config
        robot = load_pinocchio()
        self.kin = HandleKinematics(robot)
        self.model = build_mujoco(robot)
        self.data = mujoco.MjData(self.model)
        self._handle_body = self.model.body("handle").id
        self._ft_site = self.model.site("ft_site").id
        self._grip_site = self.model.site(HANDLE_FRAME).id
        self._adr_force = int(self.model.sensor_adr[self.model.sensor("ft_force").id])
        self._adr_torque = int(self.model.sensor_adr[self.model.sensor("ft_torque").id])
        b, a = scipy.signal.butter(1, cfg.ft_cutoff, fs=1.0 / CONTROL_DT)
        self._ft_b0 = float(b[0] / a[0])
        self._ft_a1 = float(a[1] / a[0])
        self.controller = ForceVelocityController(
            cfg.controller, cfg.mode, HANDLE_ROTATION, HANDLE_HEIGHT
        )
        self.limiter = SafetyLimiter(cfg.safety, CONTROL_DT)
        self.hand = SimulatedHand(cfg.hand)
        self.home_q = self.kin.inverse(
            np.array([cfg.start_xy[0], cfg.start_xy[1], HANDLE_HEIGHT]),
            HANDLE_ROTATION,
            HOME_SEED_Q,
        )
        self._reset_arm()

    # -- setup -----------------------------------------------------------------------------

    def reset(self, start_xy: tuple[float, float] | None = None) -> None:
        """Start over (a new trial): arm at rest at ``start_xy`` [m] (default: the configured
        start), clock 0, no intent, stops cleared, noise re-seeded, as a new station would be.

        Raises:
            ValueError: ``start_xy`` outside the workspace; nothing is changed then.
        """
        if start_xy is not None:
            start = np.asarray(start_xy, dtype=float)
            if start.shape != (2,) or not self.config.safety.workspace.contains(start):
                raise ValueError(f"start_xy {start_xy} must be a point inside the workspace")
            self.home_q = self.kin.inverse(
                np.array([start[0], start[1], HANDLE_HEIGHT]), HANDLE_ROTATION, self.home_q
            )
        self._reset_arm()

    def _reset_arm(self) -> None:
        self._rng = np.random.default_rng(self.config.seed)
        self._noise = np.zeros((0, 3))
        self._noise_index = 0
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = self.home_q
        self.data.act[:] = self.home_q
        # Let the servos take the handle's weight before t = 0, so the arm starts at rest.
        for _ in range(SETTLE_STEPS):
            mujoco.mj_step(self.model, self.data)
        mujoco.mj_forward(self.model, self.data)
        self.t = 0.0
        self._n_steps = 0
        self._t_skipped = 0.0
        self._intent_stamp = -math.inf
        self._estop = False
        self._protective = False
        self._stale = False
        self._limits: frozenset[str] = frozenset()
        self._move_target: np.ndarray | None = None
        self._hold = False
        self._ft_x_prev = np.zeros(3)
        self._ft_y_prev = np.zeros(3)
        self._external_force = np.zeros(3)
        self._external_until = -math.inf
        self.force = np.zeros(3)
        self.position, self.rotation, self.jacobian = self.kin.pose_and_jacobian(self.data.qpos)
        self.velocity = np.zeros(3)
        self.controller.reset()
        self.limiter.reset()
        self.hand.set_direction(np.zeros(2))
        if self.config.mode is Mode.CLOSED_LOOP:
            self.hand.grip(self.position[:2])
        else:
            self.hand.release()

    def set_mode(self, mode: Mode | str) -> None:
        """Switch the training mode between sessions (open loop: fixed grip, 4 N; closed loop:
        the hand on the handle, 6.5 N plus the measured force).

        Only with the arm at rest: no active intent and handle speed below 1 mm/s.

        Raises:
            InvalidCommandError: not a mode, or the arm is not at rest; nothing is changed.
        """
        try:
            new = Mode(mode)
        except ValueError:
            raise InvalidCommandError(
                f"mode must be one of {', '.join(m.value for m in Mode)}, got {mode!r}"
            ) from None
        if new is self.config.mode:
            return
        speed = float(np.linalg.norm(self.velocity[:2]))
        if self.controller.intent != 0 or speed > REST_SPEED:
            raise InvalidCommandError(
                f"mode change refused: the arm is not at rest (intent {self.controller.intent}, "
                f"speed {speed * 1000:.1f} mm/s)"
            )
        self.config = replace(self.config, mode=new)
        self.controller.mode = new
        self.controller.reset()
        self.hand.set_direction(np.zeros(2))
        if new is Mode.CLOSED_LOOP:
            self.hand.grip(self.position[:2])
        else:
            self.hand.release()

    # -- commands ----------------------------------------------------------------------------

    def submit_intent(self, cls: int, stamp: float, intensity: float | None = None) -> None:
        """Accept an intent message: class 0..8, produced at station time ``stamp`` [s].

        ``intensity`` is the EMG intensity reported by the host (>= 0, used only with
        proportional control). Raises :class:`InvalidCommandError` and changes nothing for
        a class outside 0..8, a non-integer class, a non-finite stamp or intensity, or a stamp
        more than :data:`FUTURE_STAMP_TOLERANCE` after the station clock (it would keep a
        stale intent alive). A stamp slightly ahead of the clock is taken as the current time;
        a stamp older than the last one, or older than the deadline, is ignored.
        """
        if isinstance(cls, bool) or not isinstance(cls, int | np.integer) or not 0 <= cls <= 8:
            raise InvalidCommandError(f"intent class must be an integer 0..8, got {cls!r}")
        if isinstance(stamp, bool) or not isinstance(stamp, float | int | np.floating):
            raise InvalidCommandError(f"intent stamp must be a number [s], got {stamp!r}")
        if not math.isfinite(stamp):
            raise InvalidCommandError(f"intent stamp must be finite, got {stamp!r}")
        if intensity is not None and (
            isinstance(intensity, bool)
            or not isinstance(intensity, float | int | np.floating)
            or not math.isfinite(intensity)
            or intensity < 0.0
        ):
            raise InvalidCommandError(f"intensity must be a finite number >= 0, got {intensity!r}")
        if stamp > self.t + FUTURE_STAMP_TOLERANCE:
            raise InvalidCommandError(
                f"intent stamp {stamp!r} s lies more than {FUTURE_STAMP_TOLERANCE} s after the "
                f"station clock {self.t:.3f} s"
            )
        stamp = min(float(stamp), self.t)  # a clock slightly ahead counts as "now"
        if stamp < self._intent_stamp:
            return  # out of order: an older message never overrides a newer one
        self._intent_stamp = stamp
        if (
            self._estop
            or self._protective
            or self._hold
            or self._move_target is not None
            or self.t - stamp > self.config.safety.intent_deadline
        ):
            return
        self.controller.set_intent(
            self.t, int(cls), self.position[:2], None if intensity is None else float(intensity)
        )

    def set_assistance(self, guidance: float, speed: float) -> None:
        """The pass's path guidance (0..1) and speed factor (0.5..1.5), see
        :mod:`myoreach.tasks.assistance`; the robot takes nothing outside those ranges.

        Raises:
            InvalidCommandError: not a finite number, or outside its range; nothing is
                changed.
        """
        try:
            self.controller.set_assistance(guidance, speed)
        except ValueError as exc:
            raise InvalidCommandError(f"assistance refused: {exc}") from None

    def set_guide_point(self, xy: tuple[float, float] | None) -> None:
        """The point of the path the guidance pulls the handle toward [m] (``None``: no
        guidance; the controller's stops clear it)."""
        self.controller.set_guide_point(xy)

    def set_patient_direction(self, direction: np.ndarray) -> None:
        """Closed loop: where the simulated hand pushes (unit (2,) or zeros)."""
        self.hand.set_direction(direction)

    def apply_external_force(self, force: np.ndarray, duration: float) -> None:
        """Push on the grip with ``force`` (3,) [N], base frame, for ``duration`` [s]."""
        f = np.asarray(force, dtype=float)
        if f.shape != (3,) or not np.all(np.isfinite(f)) or not math.isfinite(duration):
            raise InvalidCommandError("external force must be a finite (3,) vector [N]")
        self._external_force = f
        self._external_until = self.t + float(duration)

    def estop(self) -> None:
        """Emergency stop: decelerate to rest; latched until :meth:`reset_estop`. A move in
        progress is abandoned."""
        self._estop = True
        self._move_target = None
        self.controller.reset()

    def move_to(self, xy: tuple[float, float] | np.ndarray) -> None:
        """Bring the handle to ``xy`` (2,) [m] in a straight line at :data:`MOVE_SPEED`
        (slowing down on the last centimetres), through every safety limit; intents are
        ignored until it is there (:attr:`moving` turns ``False``). The clock keeps running.

        Raises:
            InvalidCommandError: a stop is latched, or ``xy`` is not a point of the
                workspace; nothing is changed.
        """
        target = np.asarray(xy, dtype=float)
        if target.shape != (2,) or not np.all(np.isfinite(target)):
            raise InvalidCommandError(f"move target must be a finite (x, y) [m], got {xy!r}")
        if not self.config.safety.workspace.contains(target):
            raise InvalidCommandError(f"move target {tuple(target)} is outside the workspace")
        if self._estop or self._protective:
            raise InvalidCommandError("move refused: an emergency or protective stop is latched")
        self.controller.reset()
        self._move_target = target

    def set_hold(self, hold: bool) -> None:
        """Hold the arm at rest (``True``): it decelerates at the stop deceleration, ignores
        intents and abandons a move, until released (a pause, a lost station peer). Unlike
        the emergency stop it is not latched: ``set_hold(False)`` releases it."""
        if hold and not self._hold:
            self._move_target = None
            self.controller.reset()
        self._hold = hold

    @property
    def held(self) -> bool:
        """The arm is held at rest (:meth:`set_hold`)."""
        return self._hold

    def cancel_move(self) -> None:
        """Abandon a move; the arm decelerates to rest where it is."""
        if self._move_target is not None:
            self._move_target = None
            self.controller.reset()

    @property
    def moving(self) -> bool:
        """A :meth:`move_to` motion is under way."""
        return self._move_target is not None

    def reset_estop(self) -> None:
        """Clear a latched emergency stop and protective stop; the arm resumes at rest."""
        self._estop = False
        self._protective = False
        self.controller.reset()

    # -- simulation --------------------------------------------------------------------------

    def _read_ft(self) -> None:
        """Gravity-compensated, low-pass-filtered F/T force in the base frame."""
        d = self.data
        r_site = d.site_xmat[self._ft_site].reshape(3, 3)
        if self._noise_index >= self._noise.shape[0]:
            # Noise rows, with the handle's weight added: gravity compensation in the same op.
            self._noise = self._rng.normal(0.0, self.config.ft_noise, (4096, 3))
            self._noise[:, 2] += HANDLE_MASS * GRAVITY
            self._noise_index = 0
        # MuJoCo's force sensor: force of the flange on the handle, site frame. The hand's
        # force is minus that, minus the handle's weight (-m g, i.e. + m g along z).
        x = (
            self._noise[self._noise_index]
            - r_site @ d.sensordata[self._adr_force : self._adr_force + 3]
        )
        self._noise_index += 1
        # First-order Butterworth (b0 == b1, a0 == 1): y = b0 (x + x_prev) - a1 y_prev.
        y = self._ft_b0 * (x + self._ft_x_prev) - self._ft_a1 * self._ft_y_prev
        self._ft_x_prev = x
        self._ft_y_prev = y
        self.force = y

    def step(self) -> None:
        """Advance one control period (2 ms): :meth:`control`, then :meth:`physics`."""
        self.control()
        self.physics()

    def physics(self) -> None:
        """One 2 ms MuJoCo step with the current actuator commands; advances the clock."""
        mujoco.mj_step(self.model, self.data)
        self._n_steps += 1
        self.t = self._n_steps * CONTROL_DT + self._t_skipped

    def control(self) -> None:
        """Sense, run the controller and the safety limits, set the actuators (no physics)."""
        d = self.data
        cfg = self.config
        q = d.qpos.copy()
        self.position, self.rotation, self.jacobian = self.kin.pose_and_jacobian(q)
        self.velocity = self.jacobian[:3] @ d.qvel
        self._read_ft()
        if math.sqrt(float(self.force @ self.force)) > cfg.safety.force_limit:
            if not self._protective:
                self.controller.reset()
            self._protective = True
        self._stale = self.t - self._intent_stamp > cfg.safety.intent_deadline
        if self._estop:
            command = self.limiter.stop(LIMIT_ESTOP)
        elif self._protective:
            command = self.limiter.stop(LIMIT_FORCE)
        elif self._hold:
            command = self.limiter.stop(LIMIT_HOLD)
        elif self._move_target is not None:
            command = self._move_command()
        elif self._stale and math.isfinite(self._intent_stamp):
            if self.controller.intent != 0 or np.any(self.controller.virtual_force):
                self.controller.reset()
            command = self.limiter.stop(LIMIT_STALE_INTENT)
        else:
            twist = self.controller.step(self.t, self.position, self.rotation, self.force)
            command = self.limiter.limit(twist, self.position[:2], self.jacobian)
        self._limits = command.limits
        d.ctrl[:6] = command.q_dot
        d.ctrl[6:] = command.q_dot
        self._apply_hand_force()

    def _move_command(self) -> LimitedCommand:
        """One period of a :meth:`move_to` motion: a position servo on the handle's (x, y)
        with the speed capped at :data:`MOVE_SPEED`, height and orientation held by the
        controller's own terms, then every safety limit."""
        assert self._move_target is not None
        error = self._move_target - self.position[:2]
        dist = float(np.hypot(*error))
        speed = float(np.hypot(*self.velocity[:2]))
        if dist < MOVE_TOLERANCE and speed < 5 * REST_SPEED:
            self._move_target = None
            self.controller.reset()
            return self.limiter.stop(LIMIT_MOVE)
        v = error * MOVE_GAIN
        norm = float(np.hypot(*v))
        if norm > MOVE_SPEED:
            v *= MOVE_SPEED / norm
        twist = self.controller.step(self.t, self.position, self.rotation, np.zeros(3))
        twist[:2] = v
        command = self.limiter.limit(twist, self.position[:2], self.jacobian)
        return LimitedCommand(command.q_dot, command.limits | {LIMIT_MOVE})

    def _apply_hand_force(self) -> None:
        """Hand (and external) force at the grip point, as a wrench on the handle body."""
        force = np.zeros(3)
        force[:2] = self.hand.step(CONTROL_DT, self.position[:2], self.velocity[:2])
        if self.t < self._external_until:
            force += self._external_force
        d = self.data
        arm = self.position - d.xipos[self._handle_body]
        d.xfrc_applied[self._handle_body, :3] = force
        d.xfrc_applied[self._handle_body, 3:] = (
            arm[1] * force[2] - arm[2] * force[1],
            arm[2] * force[0] - arm[0] * force[2],
            arm[0] * force[1] - arm[1] * force[0],
        )

    def skip_to(self, t: float) -> float:
        """Let the clock jump to ``t`` [s] without simulating the time in between.

        For a simulation that fell behind real time (its process did not get the CPU): the
        time it could not simulate is not replayed in a burst, the arm's state is kept as
        it was, and everything timed on the clock (the intent deadline, blends) sees the
        time pass, so an intent that aged meanwhile turns into rest.

        Returns:
            The time skipped [s] (0 if ``t`` is not ahead of the clock).
        """
        if not math.isfinite(t):
            raise InvalidCommandError(f"time must be finite, got {t!r}")
        skipped = max(0.0, t - self.t)
        self._t_skipped += skipped
        self.t += skipped
        return skipped

    def step_until(self, t: float) -> None:
        """Step until the station clock reaches ``t`` [s] (no-op if already there)."""
        if not math.isfinite(t):
            raise InvalidCommandError(f"time must be finite, got {t!r}")
        while self.t + 0.5 * CONTROL_DT < t:
            self.step()

    @property
    def protective_stop(self) -> bool:
        """A protective (force) stop is latched."""
        return self._protective

    @property
    def estopped(self) -> bool:
        """An emergency stop is latched."""
        return self._estop

    def ft_torque(self) -> np.ndarray:
        """Torque of the handle on the flange at the F/T site (3,) [N m], base frame (raw)."""
        d = self.data
        r_site = d.site_xmat[self._ft_site].reshape(3, 3)
        return -r_site @ d.sensordata[self._adr_torque : self._adr_torque + 3]

    def grip_position(self) -> np.ndarray:
        """MuJoCo's grip site position (3,) [m] (the Pinocchio pose is used for control)."""
        return self.data.site_xpos[self._grip_site].copy()

    def state(self) -> RobotState:
        """Snapshot of the station (see :class:`RobotState`)."""
        d = self.data
        ctrl = self.controller
        stopped = self._estop or self._protective or self._stale or self.moving or self._hold
        return RobotState(
            t=self.t,
            q=tuple(float(v) for v in d.qpos),
            q_dot=tuple(float(v) for v in d.qvel),
            position=_vec3(self.position),
            velocity=_vec3(self.velocity),
            ft_force=_vec3(self.force),
            ft_torque=_vec3(self.ft_torque()),
            intent=0 if stopped else int(ctrl.intent),
            intent_age=self.t - self._intent_stamp,
            virtual_force=(float(ctrl.virtual_force[0]), float(ctrl.virtual_force[1])),
            command_force=(float(ctrl.total_force[0]), float(ctrl.total_force[1])),
            mode=self.config.mode.value,
            limits=tuple(sorted(self._limits)),
            estop=self._estop,
            protective_stop=self._protective,
            stale=self._stale,
        )


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


__all__ = [
    "CONTROL_DT",
    "HANDLE_LENGTH",
    "MOVE_SPEED",
    "InvalidCommandError",
    "RobotStation",
    "StationConfig",
]
