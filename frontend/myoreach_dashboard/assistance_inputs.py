"""The assistance controls: path guidance and speed, fixed or adapted to the patient from pass
to pass (assist-as-needed, :mod:`myoreach.tasks.assistance`). The Session tab and the
treatment plan form use the same controls, so a plan's assistance and a session's read alike.
"""

from __future__ import annotations

from typing import Any, Final

import viser

from myoreach.tasks.assistance import (
    GUIDANCE_RANGE,
    PAPER_ASSISTANCE,
    SPEED_RANGE,
    TARGET_ERROR_RANGE_MM,
    AssistanceSettings,
    assistance_from,
)

FIXED: Final[str] = "Fixed"
ADAPTIVE: Final[str] = "Adapts to the patient"

HELP: Final[str] = (
    "**Path guidance** pulls the handle back toward the path (100 %: 4 N at 1 cm off it); "
    "**speed** is how fast the robot moves for the patient's effort (×1 is the usual).  \n"
    "**Fixed**: every pass the same (0 % and ×1 is the published session).  \n"
    "**Adapts to the patient**: after each pass, less guidance when the hand stayed close to "
    "the path, more when it strayed or the pass was not finished; faster after a pass within "
    "the target distance, slower after one more than twice as far off; always within the "
    "ranges set here."
)


def _pct(fraction: float) -> int:
    return round(100.0 * fraction)


class AssistanceInputs:
    """The controls, in a folder of ``gui`` (created where this is constructed).

    Args:
        gui: the client's GUI.
        prefix: put before every label (``"Plan "``: the plan form's read "Plan
            assistance", "Plan path guidance [%]"...), so that no two controls of a page
            share a label.
    """

    def __init__(self, gui: viser.GuiApi, prefix: str = "") -> None:
        lo, hi = (_pct(v) for v in GUIDANCE_RANGE)

        def label(name: str) -> str:
            text = f"{prefix}{name}"
            return text[:1].upper() + text[1:]

        with gui.add_folder(label("assistance: guidance and speed"), expand_by_default=False):
            self.kind = gui.add_dropdown(
                label("assistance"), options=(FIXED, ADAPTIVE), initial_value=FIXED,
                hint="Fixed, or adapted after each pass to how well the patient kept to the "
                "path",
            )  # fmt: skip
            self.guidance = gui.add_slider(
                label("path guidance [%]"), min=lo, max=hi, step=5, initial_value=0,
                hint="Pull toward the path; 0 % lets the patient's effort alone steer "
                "(the first pass's, when adapting)",
            )  # fmt: skip
            self.speed = gui.add_slider(
                label("speed [×]"), min=SPEED_RANGE[0], max=SPEED_RANGE[1], step=0.05,
                initial_value=1.0, hint="Faster is harder to keep on the path",
            )  # fmt: skip
            self.guidance_range = gui.add_multi_slider(
                label("guidance range [%]"), min=lo, max=hi, step=5, initial_value=(lo, hi),
                visible=False, hint="The lowest and highest guidance the adaptation may set",
            )  # fmt: skip
            self.speed_range = gui.add_multi_slider(
                label("speed range [×]"), min=SPEED_RANGE[0], max=SPEED_RANGE[1], step=0.05,
                initial_value=SPEED_RANGE, visible=False,
                hint="The slowest and fastest speed the adaptation may set",
            )  # fmt: skip
            self.target = gui.add_slider(
                label("target distance [mm]"), min=TARGET_ERROR_RANGE_MM[0],
                max=TARGET_ERROR_RANGE_MM[1], step=1, initial_value=5, visible=False,
                hint="How close to the path (average distance) a good pass stays",
            )  # fmt: skip
            self.help = gui.add_markdown(HELP)
        self.kind.on_update(lambda _: self._show())

    @property
    def handles(self) -> tuple[Any, ...]:
        """Every input (to disable them while a session runs)."""
        return (self.kind, self.guidance, self.speed, self.guidance_range, self.speed_range,
                self.target)  # fmt: skip

    def _show(self) -> None:
        adaptive = self.kind.value == ADAPTIVE
        for handle in (self.guidance_range, self.speed_range, self.target):
            if handle.visible != adaptive:
                handle.visible = adaptive

    def settings(self) -> AssistanceSettings:
        """The settings the controls show.

        Raises:
            ValueError: a first pass outside the ranges (the message says which).
        """
        g_lo, g_hi = (float(v) / 100.0 for v in self.guidance_range.value)
        s_lo, s_hi = (float(v) for v in self.speed_range.value)
        adaptive = self.kind.value == ADAPTIVE
        return assistance_from({
            "adaptive": adaptive,
            "guidance": round(float(self.guidance.value) / 100.0, 6),
            "speed": round(float(self.speed.value), 6),
            "guidance_min": round(g_lo, 6) if adaptive else 0.0,
            "guidance_max": round(g_hi, 6) if adaptive else 1.0,
            "speed_min": round(s_lo, 6) if adaptive else SPEED_RANGE[0],
            "speed_max": round(s_hi, 6) if adaptive else SPEED_RANGE[1],
            "target_error_mm": (float(self.target.value) if adaptive
                                else PAPER_ASSISTANCE.target_error_mm),
        })  # fmt: skip

    def value(self) -> dict[str, Any] | None:
        """The settings as the services take them (``None``: the published session's).

        Raises:
            ValueError: as :meth:`settings`.
        """
        s = self.settings()
        return None if s == PAPER_ASSISTANCE else s.as_dict()

    def set(self, data: dict[str, Any] | None) -> None:
        """Show stored settings (``None``: the published session's)."""
        s = assistance_from(data)
        # viser's handles have value setters its type hints do not show
        self.kind.value = ADAPTIVE if s.adaptive else FIXED  # type: ignore[misc]
        self.guidance.value = _pct(s.guidance)  # type: ignore[misc]
        self.speed.value = s.speed  # type: ignore[misc]
        self.guidance_range.value = (_pct(s.guidance_min), _pct(s.guidance_max))  # type: ignore[misc]
        self.speed_range.value = (s.speed_min, s.speed_max)  # type: ignore[misc]
        self.target.value = s.target_error_mm  # type: ignore[misc]
        self._show()

