"""The virtual patient for live sessions: watches the robot and the path, decides, emits sEMG.

Behaviour (a state machine stepped every ``CONTROL_DT``): the patient looks at the tracker's
target on the path and picks, among the 8 directions, the one toward it; a change of wanted
direction is acted on after a reaction time (log-normal); sometimes the patient first goes a
neighbouring (wrong) way and corrects, sometimes hesitates (rests a moment); the effort
wanders (Ornstein-Uhlenbeck) around the style's mean and declines with the session's
accumulated active time (fatigue; the EMG's own fatigue is in the synthesiser). The hand
force is effort x maximum force along the chosen direction, with first-order onset/offset
dynamics. Activations come from the cached isometric static optimisation at the robot's
current hand position, EMG from :class:`EmgSynthesizer`. A :class:`ManualInput`, when
enabled, replaces the decisions (a person drives the chain), keeping the same force dynamics.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from myoreach.channels import CHANNEL_NAMES, EMG_FS, N_CHANNELS
from myoreach.patient.activation_grid import ActivationGrid
from myoreach.patient.effort import cocontraction, cocontraction_weights
from myoreach.patient.emg_synth import EmgSynthesizer
from myoreach.patient.manual_input import ManualInput, PatientInputError
from myoreach.patient.mvc import REST_ACTIVATION, mvc_pattern
from myoreach.patient.profiles import SessionProfile, SubjectProfile
from myoreach.tasks import DIRECTIONS, PathTracker, TaskPath, direction_class

FloatArray = npt.NDArray[np.float64]

#: Behaviour update period [s].
CONTROL_DT: Final[float] = 0.005
#: Intent changes kept in :attr:`VirtualPatient.intent_changes`.
INTENT_LOG: Final[int] = 4096


@dataclass(frozen=True)
class BehaviourStyle:
    """How this patient behaves in a session.

    Attributes:
        reaction_time: Median reaction time to a change of wanted direction [s].
        reaction_spread: Log-normal spread (sigma of log) of the reaction time.
        wrong_direction_p: Probability that a new direction starts as a neighbouring one.
        wrong_duration: Time spent in the wrong direction before correcting [s].
        hesitation_rate: Hesitations (brief rests while moving) per second.
        hesitation_duration: Range of hesitation durations [s].
        effort_mean: Mean effort in [0, 1].
        effort_sd: Standard deviation of effort fluctuations.
        effort_tau: Correlation time of effort fluctuations [s].
        max_force: Hand force at effort 1 [N].
        force_tau: Time constant of force onset / offset [s].
        fatigue_time: Active time after which effort has dropped to 1/e of the way to
            ``fatigue_floor`` [s].
        fatigue_floor: Fraction of effort left when exhausted.
        arrive_tolerance: Distance to the path's end at which the patient stops [m].
    """

    reaction_time: float = 0.32
    reaction_spread: float = 0.25
    wrong_direction_p: float = 0.05
    wrong_duration: float = 0.4
    hesitation_rate: float = 0.05
    hesitation_duration: tuple[float, float] = (0.2, 0.6)
    effort_mean: float = 0.5
    effort_sd: float = 0.08
    effort_tau: float = 1.0
    max_force: float = 25.0
    force_tau: float = 0.12
    fatigue_time: float = 1200.0
    fatigue_floor: float = 0.6
    arrive_tolerance: float = 0.01


@dataclass(frozen=True)
class Intent:
    """What the patient is doing now.

    Attributes:
        cls: Executed class 0..8 (0 rest).
        effort: Effort in [0, 1].
        force_xy: Hand force the patient applies on the handle (2,) [N] (closed loop).
    """

    cls: int
    effort: float
    force_xy: FloatArray


class VirtualPatient:
    """Streaming patient: ``set_robot_state`` as the robot reports, ``generate`` EMG chunks.

    Args:
        seed: Master seed (subject, session, behaviour).
        subject: Subject number (its :class:`SubjectProfile`).
        date_group: Session number (its :class:`SessionProfile`: electrode gains, noise).
        path: Task path to follow (``None``: rest until :meth:`set_path` or manual input).
        grid: Isometric activation grid (built if not given, about 1.5 s).
        style: Behaviour parameters (default: the subject's own reaction time).
        manual: Manual input that, while enabled, overrides the behaviour.
        fs: EMG sampling rate [Hz].
        mains_hz: Power-line frequency [Hz].
    """

    def __init__(
        self,
        seed: int = 0,
        subject: int = 1,
        date_group: int = 1,
        path: TaskPath | None = None,
        grid: ActivationGrid | None = None,
        style: BehaviourStyle | None = None,
        manual: ManualInput | None = None,
        fs: float = EMG_FS,
        mains_hz: float = 50.0,
    ) -> None:
        profile = SubjectProfile.from_seed(subject, seed)
        self.style = style or BehaviourStyle(reaction_time=profile.onset_rt)
        self.grid = grid or ActivationGrid.build()
        self.manual = manual
        self.fs = float(fs)
        self.synth = EmgSynthesizer(
            profile,
            SessionProfile.from_seed(subject, date_group, seed),
            fs=fs,
            mains_hz=mains_hz,
            seed=seed,
        )
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, subject, date_group, 7]))
        self._seed_key = (seed, subject, date_group)
        self._mvc_patterns: dict[str, npt.NDArray[np.float64]] = {}
        self._mvc_level = 0.0  # level of a requested MVC, 0..1
        self._cocontraction_w = cocontraction_weights(self._rng)
        self._tracker: PathTracker | None = None
        self._target: FloatArray | None = None
        self._xy = np.array([0.0, -0.525])
        self._v = np.zeros(2)
        self._robot_t = 0.0
        self._wanted = 0
        if path is not None:
            self.set_path(path)
        self._t = 0.0  # behaviour clock [s] (samples generated / fs)
        self._sub = 0.0  # time carried toward the next control step [s]
        self._cls = 0
        self._acting = 0  # the class the force is driven toward (0 while hesitating)
        #: (patient time [s], class) each time the class the patient pushes toward changed,
        #: the newest :data:`INTENT_LOG` of them (what the classifier should follow)
        self.intent_changes: deque[tuple[float, int]] = deque(maxlen=INTENT_LOG)
        self.n_intent_changes = 0  # every change so far (the log keeps the newest)
        self._pending: list[tuple[float, int]] = []  # (time, class) switches scheduled
        self._hesitate_until = -1.0
        self._effort_dev = 0.0
        self._active_time = 0.0
        self._force = np.zeros(2)
        self._act_last = np.zeros(N_CHANNELS)

    # --- inputs -----------------------------------------------------------------------
    def set_path(self, path: TaskPath) -> None:
        """Follow ``path`` from its start."""
        self._tracker = PathTracker(path)
        self._target = None

    def rest(self) -> None:
        """Stop following the path or target and rest (until :meth:`set_path` or
        :meth:`set_target`); the force decays with the usual offset dynamics."""
        self._tracker = None
        self._target = None
        self._wanted = 0

    def set_target(self, xy: npt.ArrayLike | None) -> None:
        """Head for the point ``xy`` (2,) [m] instead of a path (``None``: rest)."""
        if xy is None:
            self.rest()
            return
        p = np.asarray(xy, dtype=np.float64)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise PatientInputError(f"target must be a finite (x, y), got {xy!r}")
        self._tracker = None
        self._target = p
        self._wanted = self._toward(p)

    def _toward(self, target: FloatArray) -> int:
        d = target - self._xy
        return 0 if np.linalg.norm(d) <= self.style.arrive_tolerance else direction_class(d)

    def set_robot_state(self, xy: npt.ArrayLike, v: npt.ArrayLike, t: float) -> None:
        """Latest robot state: hand position ``xy`` (2,) [m], velocity ``v`` (2,) [m/s],
        robot time ``t`` [s] (kept for logs; the patient's clock is its own sample count)."""
        p = np.asarray(xy, dtype=np.float64)
        vel = np.asarray(v, dtype=np.float64)
        if p.shape != (2,) or vel.shape != (2,) or not np.all(np.isfinite(np.r_[p, vel, t])):
            raise PatientInputError(f"robot state must be finite (x, y), (vx, vy), t; got {xy!r}")
        self._xy = p
        self._v = vel
        self._robot_t = float(t)
        if self._tracker is not None:
            st = self._tracker.update(p)
            self._wanted = 0 if st.done else self._toward(st.target_xy)
        elif self._target is not None:
            self._wanted = self._toward(self._target)

    # --- outputs ----------------------------------------------------------------------
    @property
    def intent(self) -> Intent:
        """What the patient currently does (class, effort, hand force)."""
        mag = float(np.linalg.norm(self._force))
        return Intent(
            cls=self._cls,
            effort=min(1.0, mag / self.style.max_force),
            force_xy=self._force.copy(),
        )

    @property
    def robot_state(self) -> tuple[FloatArray, FloatArray, float]:
        """The last robot state seen: position (2,) [m], velocity (2,) [m/s], time [s]."""
        return self._xy.copy(), self._v.copy(), self._robot_t

    @property
    def time(self) -> float:
        """The patient's clock [s] (samples generated / fs)."""
        return self._t

    def generate(self, n_samples: int) -> npt.NDArray[np.float32]:
        """The next ``n_samples`` of EMG (n, 11) float32 [V], continuous with the last chunk."""
        if n_samples < 0:
            raise PatientInputError(f"n_samples must be >= 0, got {n_samples}")
        if n_samples == 0:
            return np.zeros((0, N_CHANNELS), dtype=np.float32)
        dur = n_samples / self.fs
        steps = int(np.floor((self._sub + dur) / CONTROL_DT + 1e-9))
        t_steps = self._t - self._sub + CONTROL_DT * (1 + np.arange(steps))
        forces = np.zeros((steps, 2))
        levels = np.zeros(steps)
        for k in range(steps):
            self._step(float(t_steps[k]))
            forces[k] = self._force
            levels[k] = self._mvc_level
        self._sub = (self._sub + dur) - steps * CONTROL_DT
        # activations at the control steps, linear in between, continuous with the last chunk
        mvc = self._mvc_request()
        if steps and mvc is not None:
            # an MVC of one muscle: its pattern, at the level the smoothed effort reached
            act_steps = REST_ACTIVATION + levels[:, None] * mvc[None, :]
        elif steps:
            act_steps = self.grid.activations(np.tile(self._xy, (steps, 1)), forces)
            act_steps += cocontraction(np.hypot(forces[:, 0], forces[:, 1]), self._cocontraction_w)
        else:
            act_steps = np.zeros((0, N_CHANNELS))
        t_knots = np.concatenate([[self._t - 1.0 / self.fs], t_steps])
        a_knots = np.vstack([self._act_last[None, :], act_steps])
        t_samp = self._t + np.arange(n_samples) / self.fs
        act = np.column_stack(
            [np.interp(t_samp, t_knots, a_knots[:, j]) for j in range(N_CHANNELS)]
        )
        self._act_last = act[-1].copy()
        self._t += dur
        return self.synth.generate(act)

    def _mvc_request(self) -> npt.NDArray[np.float64] | None:
        """The MVC pattern (11,) the manual input asks for, or ``None``."""
        manual = self.manual if self.manual is not None and self.manual.enabled else None
        muscle = manual.command.mvc_muscle if manual is not None else ""
        if not muscle:
            return None
        if muscle not in self._mvc_patterns:
            i = CHANNEL_NAMES.index(muscle)
            rng = np.random.default_rng(np.random.SeedSequence([*self._seed_key, i, 0xC]))
            self._mvc_patterns[muscle] = mvc_pattern(muscle, rng)
        return self._mvc_patterns[muscle]

    # --- behaviour --------------------------------------------------------------------
    def _step(self, t: float) -> None:
        st = self.style
        dt = CONTROL_DT
        manual = self.manual if self.manual is not None and self.manual.enabled else None
        if manual is not None:
            cmd = manual.command
            self._pending.clear()
            self._cls = cmd.direction
            effort = cmd.effort
        else:
            self._decide(t)
            a = np.exp(-dt / st.effort_tau)
            self._effort_dev = (
                a * self._effort_dev
                + st.effort_sd * np.sqrt(1 - a * a) * self._rng.standard_normal()
            )
            fat = st.fatigue_floor + (1 - st.fatigue_floor) * np.exp(
                -self._active_time / st.fatigue_time
            )
            effort = float(np.clip((st.effort_mean + self._effort_dev) * fat, 0.0, 1.0))
        cls = 0 if t < self._hesitate_until else self._cls
        if cls != self._acting:
            self._acting = cls
            self.intent_changes.append((t, cls))
            self.n_intent_changes += 1
        target = DIRECTIONS[cls] * effort * st.max_force
        self._force += (target - self._force) * (1 - np.exp(-dt / st.force_tau))
        # the level of a requested MVC rises and falls with the same time constant
        mvc_goal = effort if manual is not None and manual.command.mvc_muscle else 0.0
        self._mvc_level += (mvc_goal - self._mvc_level) * (1 - np.exp(-dt / st.force_tau))
        if cls != 0:
            self._active_time += dt

    def _decide(self, t: float) -> None:
        st = self.style
        last_target = self._pending[-1][1] if self._pending else self._cls
        if self._wanted != last_target:
            rt = st.reaction_time * float(np.exp(st.reaction_spread * self._rng.standard_normal()))
            self._pending = [p for p in self._pending if p[0] <= t]
            if self._wanted != 0 and self._rng.random() < st.wrong_direction_p:
                wrong = (self._wanted - 1 + int(self._rng.choice([-1, 1]))) % 8 + 1
                self._pending += [(t + rt, wrong), (t + rt + st.wrong_duration, self._wanted)]
            else:
                self._pending.append((t + rt, self._wanted))
        while self._pending and self._pending[0][0] <= t:
            self._cls = self._pending.pop(0)[1]
        if (
            self._cls != 0
            and t >= self._hesitate_until
            and self._rng.random() < st.hesitation_rate * CONTROL_DT
        ):
            self._hesitate_until = t + float(self._rng.uniform(*st.hesitation_duration))
