"""Shared helpers of the classifier commands: consoles, clean failures, option parsing."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn

import typer
from rich.console import Console

if TYPE_CHECKING:
    from myoreach_models.hyperparameters import Hyperparameters


def err_console() -> Console:
    """Console on stderr (progress, messages), so stdout can carry JSON."""
    return Console(stderr=True, soft_wrap=True)


def fail(message: str) -> NoReturn:
    """Print ``error: message`` on stderr and exit with code 2 (no traceback)."""
    err_console().print(f"[red]error:[/red] {message}", markup=True, highlight=False)
    raise typer.Exit(code=2)


def parse_subjects(text: str | None) -> list[int] | None:
    """``"1,2,3"`` or ``"1-3"`` → ``[1, 2, 3]``; None → None."""
    if text is None or not text.strip():
        return None
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip().upper().removeprefix("S")
            if "-" in part:
                lo, hi = part.split("-", 1)
                out.extend(range(int(lo), int(hi.upper().removeprefix("S")) + 1))
            elif part:
                out.append(int(part))
    except ValueError:
        fail(f"--subjects must be like 1,2,3 or 1-3, got {text!r}")
    if not out or min(out) < 1:
        fail(f"--subjects must name subjects >= 1, got {text!r}")
    return out


def parse_hyperparameters(text: str | None) -> Hyperparameters | None:
    """``--hp``: a JSON object of Table 1 values (e.g. ``myoreach tune``'s ``best_params``),
    inline or in a file; missing names keep their defaults. None → None."""
    from myoreach_models.hyperparameters import HyperparameterError, Hyperparameters

    if text is None or not text.strip():
        return None
    source = text
    if not text.lstrip().startswith("{"):
        path = Path(text)
        if not path.is_file():
            fail(f"--hp: {text!r} is neither a JSON object nor a file")
        source = path.read_text()
    try:
        values = json.loads(source)
    except json.JSONDecodeError as exc:
        fail(f"--hp: not valid JSON: {exc}")
    if isinstance(values, dict) and isinstance(values.get("best_params"), dict):
        values = values["best_params"]  # the JSON that `myoreach tune --json` prints
    if not isinstance(values, dict):
        fail("--hp must be a JSON object of hyperparameter names and values")
    try:
        return Hyperparameters.from_dict(values)
    except (HyperparameterError, TypeError) as exc:
        fail(f"--hp: {exc}")


def user_errors() -> tuple[type[Exception], ...]:
    """Exception types that mean bad input (reported as a message, not a traceback)."""
    from myoreach.signal import SignalError
    from myoreach_models.classifier import ClassifierError
    from myoreach_models.datasets.contraction_intensity import DatasetError
    from myoreach_models.hyperparameters import HyperparameterError
    from myoreach_models.postprocess import PostProcessError
    from myoreach_models.registry import RegistryError
    from myoreach_models.stream_spec import StreamMismatchError

    return (
        SignalError,
        ClassifierError,
        DatasetError,
        HyperparameterError,
        PostProcessError,
        RegistryError,
        StreamMismatchError,
    )
