"""How a person produces a cued force: reaction time, ramps, effort and direction variability.

Used offline by the isometric protocol (vectorised over a whole recording) and by the live
virtual patient. Force directions use ``myoreach.tasks.DIRECTIONS`` (class 1 = +y forward,
clockwise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import signal

from myoreach.channels import N_CHANNELS
from myoreach.tasks import DIRECTIONS

FloatArray = npt.NDArray[np.float64]


def smoothstep(x: npt.ArrayLike) -> FloatArray:
    """Raised-cosine ramp: 0 for x <= 0, 1 for x >= 1, smooth in between."""
    c = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.asarray(0.5 - 0.5 * np.cos(np.pi * c), dtype=np.float64)


def ou_noise(rng: np.random.Generator, n: int, dt: float, tau: float) -> FloatArray:
    """Unit-variance Ornstein-Uhlenbeck process (n,) with correlation time ``tau`` [s]."""
    a = np.exp(-dt / tau)
    drive = rng.standard_normal(n) * np.sqrt(1 - a * a)
    zi = np.array([rng.standard_normal() * a])
    out, _ = signal.lfilter([1.0], [1.0, -a], drive, zi=zi)
    return np.asarray(out, dtype=np.float64)


@dataclass(frozen=True)
class EffortStyle:
    """Behavioural parameters of a person following force cues.

    Attributes:
        reaction_time: Mean delay from a cue change to the start of the response [s].
        reaction_sd: Its standard deviation [s].
        ramp: Range of rise / fall durations [s].
        level_sd: Per-contraction relative error of the force level.
        wobble_sd: Relative fluctuation of force within a contraction.
        wobble_tau: Correlation time of that fluctuation [s].
        angle_sd: Per-contraction direction error [rad].
        angle_wobble: Direction fluctuation within a contraction [rad].
        wrong_direction_p: Probability of starting toward a neighbouring direction.
    """

    reaction_time: float = 0.33
    reaction_sd: float = 0.08
    ramp: tuple[float, float] = (0.25, 0.6)
    level_sd: float = 0.1
    wobble_sd: float = 0.08
    wobble_tau: float = 0.4
    angle_sd: float = np.deg2rad(7.0)
    angle_wobble: float = np.deg2rad(5.0)
    wrong_direction_p: float = 0.04


#: Tonic activation of every muscle at rest.
TONIC_ACTIVATION = 0.004

#: Co-contraction added to every muscle at 25 N, times its weight in [0.3, 1].
COCONTRACTION_AT_25N = 0.03


def cocontraction_weights(rng: np.random.Generator) -> FloatArray:
    """Per-muscle co-contraction weights (11,) in [0.3, 1]."""
    return rng.uniform(0.3, 1.0, N_CHANNELS)


def cocontraction(force_mag: npt.ArrayLike, weights: npt.ArrayLike) -> FloatArray:
    """Stabilising co-contraction (n, 11) for hand force magnitudes (n,) [N]: a tonic floor
    plus a part growing with effort, beyond the static optimisation's minimal solution."""
    m = np.asarray(force_mag, dtype=np.float64)[:, None]
    w = np.asarray(weights, dtype=np.float64)[None, :]
    return np.asarray(TONIC_ACTIVATION + COCONTRACTION_AT_25N * (m / 25.0) * w, dtype=np.float64)


def _rotate(v: FloatArray, ang: FloatArray) -> FloatArray:
    """Rotate 2-vectors v (n, 2) counter-clockwise by ``ang`` (n,) [rad]."""
    c, s = np.cos(ang), np.sin(ang)
    return np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]])


def cued_force(
    classes: npt.ArrayLike,
    phase_duration: float,
    level: float,
    rng: np.random.Generator,
    style: EffortStyle | None = None,
    fs: float = 200.0,
) -> FloatArray:
    """Hand force (n, 2) [N] of a person following a sequence of cued classes.

    Args:
        classes: Cued class of each phase (0 rest, 1..8 direction), in order.
        phase_duration: Duration of each phase [s].
        level: Cued force magnitude [N].
        rng: Random generator (behaviour of this recording).
        style: Behaviour parameters.
        fs: Rate of the returned force [Hz]; n = len(classes) * phase_duration * fs.
    """
    st = style or EffortStyle()
    cls = np.asarray(classes, dtype=int)
    n = round(cls.size * phase_duration * fs)
    t = np.arange(n) / fs
    force = np.zeros((n, 2))
    for i, c in enumerate(cls):
        if c == 0:
            continue
        t0 = i * phase_duration
        on = t0 + max(0.12, rng.normal(st.reaction_time, st.reaction_sd))
        off = t0 + phase_duration + max(0.1, rng.normal(0.9 * st.reaction_time, st.reaction_sd))
        up, down = rng.uniform(*st.ramp), rng.uniform(*st.ramp)
        env = smoothstep((t - on) / up) * (1.0 - smoothstep((t - off) / down))
        sel = env > 0
        m = int(sel.sum())
        if m == 0:
            continue
        mag = (
            level
            * rng.normal(1.0, st.level_sd)
            * (1.0 + st.wobble_sd * ou_noise(rng, m, 1 / fs, st.wobble_tau))
        )
        ang = rng.normal(0.0, st.angle_sd) + st.angle_wobble * ou_noise(rng, m, 1 / fs, 0.6)
        u = np.tile(DIRECTIONS[c], (m, 1))
        if rng.random() < st.wrong_direction_p:
            wrong = DIRECTIONS[(c - 1 + rng.choice([-1, 1])) % 8 + 1]
            k = smoothstep((t[sel] - on - rng.uniform(0.4, 0.9)) / 0.3)[:, None]
            u = (1 - k) * wrong + k * u
            u /= np.linalg.norm(u, axis=1, keepdims=True)
        force[sel] = _rotate(u, ang) * (env[sel] * np.maximum(mag, 0.0))[:, None]
    return force
