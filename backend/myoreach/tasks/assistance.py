"""How much the robot helps in a pass, how hard the pass is, and assist-as-needed.

Two settings of a pass, both applied by the robot's controller (``myoreach_sim.controller``):

- **Path guidance** ``g`` in [0, 1]: a virtual spring pulls the handle toward the nearest
  point of the path, with stiffness ``g ·`` :data:`GUIDANCE_STIFFNESS` (400 N/m at g = 1:
  4 N at 1 cm off the path), its force capped at :data:`GUIDANCE_FORCE_MAX` (4 N). The
  point is the projection of the handle on the path (the robot's tracker of the pass), so
  the spring corrects straying; the patient's intent still moves the handle on.
- **Speed** ``s`` in [0.5, 1.5] (:data:`SPEED_RANGE`): the intent's virtual force (the
  paper's 4 N open loop, 6.5 N closed loop) is multiplied by ``s``, and with it the handle's
  speed (0.075 m/s open loop at s = 1). Faster is harder to keep on the path.

The paper's session is :data:`PAPER_ASSISTANCE`: no guidance, speed 1, fixed.

**Assist-as-needed** (``adaptive``): after every pass that ended ``completed`` or timed
out, the next pass's settings follow the pass's error ``e``, the RMS distance of the hand
from the path [mm] (a pass that timed out or could not be scored counts as
``2 · target_error_mm``):

- guidance, the error-based update law of Emken et al. (J NeuroEng Rehabil 2007, 4:8):
  ``g' = clip(f · g + c · e, g_min, g_max)`` with forgetting factor ``f`` =
  :data:`FORGETTING` (0.7) and gain ``c = (1 - f) / (2 · target_error_mm)``, so that a
  patient who keeps erring by ``e`` settles at ``g = e / (2 · target_error_mm)`` (full
  guidance at twice the target error, none with no error): the help fades as performance
  rises, and returns when it falls;
- speed, a performance staircase (Krebs et al., Auton Robots 2003): ``+`` :data:`SPEED_STEP`
  after a completed pass with ``e <= target_error_mm``, ``-`` :data:`SPEED_STEP` after a
  pass with ``e > 2 · target_error_mm`` or one that timed out, unchanged otherwise, within
  ``[speed_min, speed_max]``.

The limits are the clinician's (``guidance_min`` ... ``speed_max``); the robot refuses any
pass setting outside :data:`GUIDANCE_RANGE` / :data:`SPEED_RANGE` whatever it is told.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Final

#: Guidance spring stiffness at guidance 1 [N/m].
GUIDANCE_STIFFNESS: Final[float] = 400.0
#: Largest guidance force [N].
GUIDANCE_FORCE_MAX: Final[float] = 4.0
#: Path guidance a pass may have (fraction of :data:`GUIDANCE_STIFFNESS`).
GUIDANCE_RANGE: Final[tuple[float, float]] = (0.0, 1.0)
#: Speed factor a pass may have.
SPEED_RANGE: Final[tuple[float, float]] = (0.5, 1.5)
#: Target error a clinician may set [mm].
TARGET_ERROR_RANGE_MM: Final[tuple[float, float]] = (1.0, 30.0)
#: Forgetting factor f of the guidance update law.
FORGETTING: Final[float] = 0.7
#: Speed change per pass of the staircase.
SPEED_STEP: Final[float] = 0.1


@dataclass(frozen=True)
class PassAssistance:
    """The settings of one pass.

    Attributes:
        guidance: path guidance in :data:`GUIDANCE_RANGE`.
        speed: speed factor in :data:`SPEED_RANGE`.
    """

    guidance: float = 0.0
    speed: float = 1.0


def stored_pass(guidance: float | None, speed: float | None) -> PassAssistance:
    """A stored pass's settings; ``None`` (a pass stored before they were kept) is the
    paper's: no guidance, speed 1."""
    paper = PassAssistance()
    return PassAssistance(
        paper.guidance if guidance is None else float(guidance),
        paper.speed if speed is None else float(speed),
    )


@dataclass(frozen=True)
class AssistanceSettings:
    """A session's (or a treatment plan's) assistance: the first pass's settings and, when
    ``adaptive``, the clinician's limits of the assist-as-needed rule.

    Attributes:
        adaptive: adapt the settings from pass to pass (else every pass has the first's).
        guidance: first pass's path guidance, in [guidance_min, guidance_max].
        speed: first pass's speed factor, in [speed_min, speed_max].
        guidance_min, guidance_max: guidance limits, within :data:`GUIDANCE_RANGE`.
        speed_min, speed_max: speed limits, within :data:`SPEED_RANGE`.
        target_error_mm: the RMS distance from the path the patient should stay within
            [mm], in :data:`TARGET_ERROR_RANGE_MM`.
    """

    adaptive: bool = False
    guidance: float = 0.0
    speed: float = 1.0
    guidance_min: float = 0.0
    guidance_max: float = 1.0
    speed_min: float = 0.5
    speed_max: float = 1.5
    target_error_mm: float = 5.0

    @property
    def first(self) -> PassAssistance:
        """The first pass's settings."""
        return PassAssistance(self.guidance, self.speed)

    def as_dict(self) -> dict[str, Any]:
        """The settings as JSON-able values (as stored)."""
        return asdict(self)


#: The paper's session: no guidance, speed 1, fixed.
PAPER_ASSISTANCE: Final[AssistanceSettings] = AssistanceSettings()


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return v


def _within(name: str, v: float, lo: float, hi: float) -> None:
    if not lo <= v <= hi:
        raise ValueError(f"{name} must be in [{lo:g}, {hi:g}], got {v:g}")


def check_pass_assistance(guidance: object, speed: object) -> PassAssistance:
    """One pass's settings, checked.

    Raises:
        ValueError: not a finite number, or outside :data:`GUIDANCE_RANGE` /
            :data:`SPEED_RANGE` (the message names the setting and its range).
    """
    g = _number("guidance", guidance)
    s = _number("speed", speed)
    _within("guidance", g, *GUIDANCE_RANGE)
    _within("speed", s, *SPEED_RANGE)
    return PassAssistance(g, s)


def assistance_from(data: object) -> AssistanceSettings:
    """Settings from stored or submitted values (``None``: :data:`PAPER_ASSISTANCE`);
    missing keys take the defaults.

    Raises:
        ValueError: not a mapping, an unknown key, a value that is not a number (``adaptive``: not a
            boolean), a setting outside its range, a minimum above its maximum, or a first
            setting outside the limits (the message says which).
    """
    if data is None:
        return PAPER_ASSISTANCE
    if not isinstance(data, dict):
        raise ValueError("assistance must be an object of named settings")
    known = {f.name for f in fields(AssistanceSettings)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(f"unknown assistance setting(s): {', '.join(unknown)}")
    adaptive = data.get("adaptive", False)
    if not isinstance(adaptive, bool):
        raise ValueError(f"adaptive must be true or false, got {adaptive!r}")
    values = {
        name: _number(name, data.get(name, getattr(PAPER_ASSISTANCE, name)))
        for name in known - {"adaptive"}
    }
    for name, rng in (
        ("guidance", GUIDANCE_RANGE),
        ("guidance_min", GUIDANCE_RANGE),
        ("guidance_max", GUIDANCE_RANGE),
        ("speed", SPEED_RANGE),
        ("speed_min", SPEED_RANGE),
        ("speed_max", SPEED_RANGE),
        ("target_error_mm", TARGET_ERROR_RANGE_MM),
    ):
        _within(name, values[name], *rng)
    for knob in ("guidance", "speed"):
        lo, hi, v = values[f"{knob}_min"], values[f"{knob}_max"], values[knob]
        if lo > hi:
            raise ValueError(f"{knob}_min ({lo:g}) is above {knob}_max ({hi:g})")
        if adaptive and not lo <= v <= hi:
            raise ValueError(f"the first pass's {knob} ({v:g}) is outside [{lo:g}, {hi:g}]")
    return AssistanceSettings(adaptive=adaptive, **values)


@dataclass(frozen=True)
class AssistanceChange:
    """The next pass's settings and why.

    Attributes:
        level: the next pass's settings.
        note: one line for the clinician, e.g. ``"error 3.1 mm <= 5 mm: guidance 0.50 ->
            0.44, speed 1.00 -> 1.10"``.
    """

    level: PassAssistance
    note: str


def next_assistance(
    settings: AssistanceSettings,
    level: PassAssistance,
    *,
    completed: bool,
    rms_error_mm: float | None,
) -> AssistanceChange:
    """The settings after a pass (see the module docstring); unchanged when not adaptive.

    Args:
        settings: the session's settings and limits.
        level: the settings of the pass that just ended.
        completed: the pass reached the path's end (False: it timed out).
        rms_error_mm: the pass's RMS distance from the path [mm] (``None``: not scored).
    """
    if not settings.adaptive:
        return AssistanceChange(level, "")
    target = settings.target_error_mm
    scored = rms_error_mm is not None and math.isfinite(rms_error_mm) and completed
    e = float(rms_error_mm) if scored and rms_error_mm is not None else 2.0 * target
    gain = (1.0 - FORGETTING) / (2.0 * target)
    raw = round(FORGETTING * level.guidance + gain * e, 6)  # rounded, then within the limits
    guidance = min(max(raw, settings.guidance_min), settings.guidance_max)
    speed = level.speed
    if completed and scored and e <= target:
        speed += SPEED_STEP
        why = f"error {e:.1f} mm <= {target:g} mm"
    elif not scored or e > 2.0 * target:
        speed -= SPEED_STEP
        why = f"error {e:.1f} mm > {2 * target:g} mm" if scored else "the pass was not completed"
    else:
        why = f"error {e:.1f} mm"
    speed = min(max(round(speed, 6), settings.speed_min), settings.speed_max)
    nxt = PassAssistance(guidance, speed)
    note = (
        f"{why}: guidance {level.guidance:.2f} -> {nxt.guidance:.2f}, "
        f"speed {level.speed:.2f} -> {nxt.speed:.2f}"
    )
    return AssistanceChange(nxt, note)


def describe(settings: AssistanceSettings) -> str:
    """The settings in words, e.g. ``adapts to the patient, from 60 % path guidance, speed
    ×1.00 (guidance 20-100 %, speed ×0.80-1.20, target 5 mm)``."""
    s = settings
    first = f"{100 * s.guidance:.0f} % path guidance, speed ×{s.speed:.2f}"
    if not s.adaptive:
        if s == PAPER_ASSISTANCE:
            return "the published session's (no path guidance, speed ×1.00)"
        return f"fixed: {first}"
    return (
        f"adapts to the patient, from {first} (guidance {100 * s.guidance_min:.0f}-"
        f"{100 * s.guidance_max:.0f} %, speed ×{s.speed_min:.2f}-{s.speed_max:.2f}, target "
        f"{s.target_error_mm:g} mm)"
    )
