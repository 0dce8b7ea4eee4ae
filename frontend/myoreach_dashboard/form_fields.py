"""The forms of the Patients tab: the text of their fields as values (numbers and dates typed
by a clinician, with a clear message for what cannot be read:
:class:`~myoreach_dashboard.records.RecordError`) and their actions, a refusal shown."""

from __future__ import annotations

from collections.abc import Callable
from datetime import date

import viser

from myoreach_dashboard.records import RecordError


def act(
    touch: Callable[[], None], message: viser.GuiMarkdownHandle, action: Callable[[], None]
) -> None:
    """Run a form's ``action`` after ``touch`` (the idle timer); a refusal
    (:class:`RecordError`) is shown in ``message`` in bold, with nothing changed."""
    touch()
    try:
        action()
    except RecordError as e:
        message.content = f"**{e}**"


def optional_number(text: str, name: str, kind: type[float] | type[int]) -> float | int | None:
    """``text`` as a number of ``kind``; ``None`` when empty (unknown).

    Raises:
        RecordError: not a number.
    """
    text = text.strip()
    if not text:
        return None
    try:
        return kind(text)
    except ValueError as e:
        raise RecordError(f"{name} must be a number, got {text!r}") from e


def parse_day(text: str, name: str) -> date | None:
    """``text`` as a date (``None`` when empty).

    Raises:
        RecordError: not YYYY-MM-DD.
    """
    text = text.strip()
    if not text:
        return None
    try:
        return date.fromisoformat(text)
    except ValueError:
        raise RecordError(f"{name} must be a date YYYY-MM-DD, got {text!r}") from None
