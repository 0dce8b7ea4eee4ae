"""What a classifier expects of its input stream, and the check that refuses a mismatch."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any


class StreamMismatchError(ValueError):
    """The live stream does not match the stream a model was trained on."""


@dataclass(frozen=True)
class StreamSpec:
    """The input contract of a trained classifier.

    Attributes:
        channel_names: Muscle (or electrode) of each channel, in order.
        fs: Sampling rate [Hz].
        window: Window length [samples].
        increment: Step between consecutive windows [samples].
        classes: Class label of each output column of ``predict_proba``.
        preprocessing: Settings of the preprocessing applied before windowing (JSON-able).
    """

    channel_names: tuple[str, ...]
    fs: float
    window: int
    increment: int
    classes: tuple[int, ...]
    preprocessing: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.channel_names:
            raise ValueError("a stream needs at least one channel")
        if not self.fs > 0 or self.window < 1 or self.increment < 1:
            raise ValueError(
                f"need fs > 0, window >= 1, increment >= 1; got {self.fs}, {self.window}, "
                f"{self.increment}"
            )
        if len(self.classes) < 2:
            raise ValueError(f"need at least two classes, got {self.classes}")

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return len(self.channel_names)

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return {
            "channel_names": list(self.channel_names),
            "fs": float(self.fs),
            "window": int(self.window),
            "increment": int(self.increment),
            "classes": [int(c) for c in self.classes],
            "preprocessing": dict(self.preprocessing),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> StreamSpec:
        """Inverse of :meth:`to_dict`."""
        return cls(
            channel_names=tuple(str(c) for c in data["channel_names"]),
            fs=float(data["fs"]),
            window=int(data["window"]),
            increment=int(data["increment"]),
            classes=tuple(int(c) for c in data["classes"]),
            preprocessing=dict(data.get("preprocessing", {})),
        )

    def mismatches(
        self,
        *,
        channel_names: tuple[str, ...] | list[str] | None = None,
        fs: float | None = None,
        window: int | None = None,
        increment: int | None = None,
        preprocessing: dict[str, Any] | None = None,
    ) -> list[str]:
        """Human-readable differences between this spec and a live stream (empty = match).

        Only the given properties of the live stream are compared.
        """
        out: list[str] = []
        if channel_names is not None and tuple(channel_names) != self.channel_names:
            out.append(
                f"channels: model expects {len(self.channel_names)} {list(self.channel_names)}, "
                f"stream has {len(channel_names)} {list(channel_names)}"
            )
        if fs is not None and not math.isclose(fs, self.fs, rel_tol=1e-9):
            out.append(f"sampling rate: model expects {self.fs} Hz, stream has {fs} Hz")
        if window is not None and window != self.window:
            out.append(f"window: model expects {self.window} samples, stream uses {window}")
        if increment is not None and increment != self.increment:
            out.append(
                f"increment: model expects {self.increment} samples, stream uses {increment}"
            )
        if preprocessing is not None and dict(preprocessing) != self.preprocessing:
            out.append(
                f"preprocessing: model expects {self.preprocessing}, stream uses {preprocessing}"
            )
        return out

    def check(
        self,
        *,
        channel_names: tuple[str, ...] | list[str] | None = None,
        fs: float | None = None,
        window: int | None = None,
        increment: int | None = None,
        preprocessing: dict[str, Any] | None = None,
    ) -> None:
        """Raise :class:`StreamMismatchError` if the live stream differs from this spec."""
        problems = self.mismatches(
            channel_names=channel_names,
            fs=fs,
            window=window,
            increment=increment,
            preprocessing=preprocessing,
        )
        if problems:
            raise StreamMismatchError("stream does not match the model: " + "; ".join(problems))
