"""Preprocessing configuration (the paper's section 3.2 chain, with its parameters)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from myoreach.channels import EMG_FS
from myoreach.signal.errors import SignalError


class PreprocessConfig(BaseModel):
    """Parameters of the preprocessing chain: band-pass -> notch -> rectification -> envelope.

    Defaults are the paper's (section 3.2): 4th-order Butterworth band-pass 20-450 Hz and a
    50 Hz notch at 2000 Hz; the envelope low-pass (which the paper does not specify) is a
    2nd-order Butterworth at 5 Hz.

    Band edges must lie strictly inside (0, fs/2): a band edge at or above Nyquist is an
    error (``SignalError``), never silently clipped, because a quietly different filter
    would make recordings at different rates incomparable. At 1000 Hz (the real
    ContractionIntensity data) the default 450 Hz edge is valid (Nyquist 500 Hz). Notch
    harmonics at or above Nyquist are skipped; a notch fundamental at or above Nyquist is
    an error.

    Any invalid value raises :class:`SignalError` (a ``ValueError``) at construction, also
    through ``model_validate`` / ``model_validate_json`` (e.g. a config stored with a model).

    Attributes:
        fs: sampling rate [Hz].
        band_hz: (low, high) band-pass edges [Hz], ``0 < low < high < fs/2``.
        band_order: Butterworth order N passed to ``scipy.signal.butter`` for the
            band-pass (the band-pass has 2N poles, N per edge, as in scipy and LibEMG).
        notch_hz: mains fundamental [Hz] (50 or 60), or None for no notch.
        notch_harmonics: how many of f0, 2 f0, 3 f0, ... to notch (those below Nyquist).
        notch_q: quality factor of each notch (``scipy.signal.iirnotch``; -3 dB width f0/Q).
        envelope_hz: cut-off of the envelope low-pass [Hz], below fs/2.
        envelope_order: Butterworth order of the envelope low-pass.
        initial_state: state of the band-pass + notch cascade at the first sample:
            ``"rest"`` (zero state, the default: what ``scipy.signal.sosfilt`` does) or
            ``"steady"`` (the steady state for a constant input equal to the first sample,
            ``scipy.signal.sosfilt_zi`` scaled per channel), which removes the start-up
            transient a DC offset of the electrodes otherwise causes. The envelope filter
            always starts at rest.
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    fs: float = Field(default=EMG_FS, gt=0, allow_inf_nan=False)
    band_hz: tuple[float, float] = (20.0, 450.0)
    band_order: int = Field(default=4, ge=1, le=12)
    notch_hz: float | None = Field(default=50.0, gt=0, allow_inf_nan=False)
    notch_harmonics: int = Field(default=1, ge=1, le=50)
    notch_q: float = Field(default=30.0, gt=0, allow_inf_nan=False)
    envelope_hz: float = Field(default=5.0, gt=0, allow_inf_nan=False)
    envelope_order: int = Field(default=2, ge=1, le=12)
    initial_state: Literal["rest", "steady"] = "rest"

    if not TYPE_CHECKING:  # keep the pydantic-generated signatures for type checkers

        def __init__(self, **data: Any) -> None:
            try:
                super().__init__(**data)
            except ValidationError as exc:
                raise SignalError(f"invalid PreprocessConfig: {exc}") from None

        @classmethod
        def model_validate(cls, *args: Any, **kwargs: Any) -> PreprocessConfig:
            try:
                return super().model_validate(*args, **kwargs)
            except ValidationError as exc:
                raise SignalError(f"invalid PreprocessConfig: {exc}") from None

        @classmethod
        def model_validate_json(cls, *args: Any, **kwargs: Any) -> PreprocessConfig:
            try:
                return super().model_validate_json(*args, **kwargs)
            except ValidationError as exc:
                raise SignalError(f"invalid PreprocessConfig: {exc}") from None

    @model_validator(mode="after")
    def _check_against_nyquist(self) -> PreprocessConfig:
        nyquist = self.fs / 2.0
        low, high = self.band_hz
        if not (0.0 < low < high):
            raise ValueError(f"band_hz must satisfy 0 < low < high, got {self.band_hz}")
        if high >= nyquist:
            raise ValueError(
                f"band-pass upper edge {high} Hz must be below Nyquist {nyquist} Hz "
                f"(fs = {self.fs} Hz); lower band_hz[1] or raise fs"
            )
        if self.notch_hz is not None and self.notch_hz >= nyquist:
            raise ValueError(f"notch_hz {self.notch_hz} Hz must be below Nyquist {nyquist} Hz")
        if self.envelope_hz >= nyquist:
            raise ValueError(
                f"envelope_hz {self.envelope_hz} Hz must be below Nyquist {nyquist} Hz"
            )
        return self

    @property
    def nyquist(self) -> float:
        """Nyquist frequency fs/2 [Hz]."""
        return self.fs / 2.0

    @property
    def notch_frequencies(self) -> tuple[float, ...]:
        """Notched frequencies [Hz]: k f0 for k = 1..notch_harmonics, those below Nyquist."""
        if self.notch_hz is None:
            return ()
        freqs = (k * self.notch_hz for k in range(1, self.notch_harmonics + 1))
        return tuple(f for f in freqs if f < self.nyquist)
