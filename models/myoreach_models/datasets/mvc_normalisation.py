"""Per-session MVC normalisation of a classifier's input windows.

Sensors put on again on another day change each channel's gain (placement, skin impedance);
the MVC trials of the same day see the same gain. Dividing each channel of the preprocessed
signal by that day's MVC reference (:func:`myoreach.signal.mvc_reference.compute_mvc`) turns
the windows into fractions of MVC, the same on every day: the normalisation the paper's
protocol records its MVC trials for (section 3.2). The fractions are expressed on a nominal
scale, every channel's MVC mapped to :data:`REFERENCE_MVC_V`, so that features with thresholds
in volts (WAMP's 10 µV) keep their meaning. A model trained on normalised windows says
so in its preprocessing record (:data:`MVC_KEY`), so the live stream must be normalised the
same way (the host divides by the patient's latest calibration).
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from myoreach.channels import CHANNEL_NAMES
from myoreach.patient.protocol import mvc_name
from myoreach.recording import Recording, RecordingError, load_recording
from myoreach.signal.errors import SignalError
from myoreach.signal.mvc_reference import compute_mvc
from myoreach.signal.normalisation import check_mvc
from myoreach_models.datasets.contraction_intensity import DatasetError

#: Key of a model's preprocessing record: the windows were divided by the session's MVC.
MVC_KEY: Final[str] = "mvc_normalised"

#: The MVC every channel is rescaled to [V]: a typical MVC envelope of this array (0.2-1 mV).
REFERENCE_MVC_V: Final[float] = 5e-4

#: Session key of an MVC reference: (subject, date group).
Session = tuple[int, int]


def needs_mvc(preprocessing: dict[str, Any]) -> bool:
    """Whether a model with this preprocessing record takes MVC-normalised windows."""
    return bool(preprocessing.get(MVC_KEY, False))


def protocol_mvc(
    data_dir: Path, sessions: Iterable[Session], mains_hz: float | None
) -> dict[Session, npt.NDArray[np.float64]]:
    """The MVC reference of each session from the protocol's MVC trials.

    Reads ``data_dir/mvc/S{subject}_D{date}_mvc_{muscle}.npz`` (what ``synth-protocol``
    writes, one trial per muscle) and takes each channel's reference from its own muscle's
    trial, with the mains notch ``mains_hz`` [Hz] of the signal chain (None: no notch).

    Returns:
        ``(subject, date group) →`` (11,) MVC reference [V].

    Raises:
        DatasetError: a session without all 11 trials (the missing files are named), or an
            unreadable or flat trial.
    """
    refs: dict[Session, npt.NDArray[np.float64]] = {}
    for subject, date in sorted(set(sessions)):
        paths = {m: Path(data_dir) / "mvc" / mvc_name(subject, date, m) for m in CHANNEL_NAMES}
        missing = [p.name for p in paths.values() if not p.is_file()]
        if missing:
            raise DatasetError(
                f"MVC normalisation needs the 11 MVC trials of subject {subject}, date group "
                f"{date} in {Path(data_dir) / 'mvc'}; missing: {', '.join(missing)}"
            )
        where = f"MVC trials of subject {subject}, date {date}"
        refs[(subject, date)] = _trials_mvc(paths, mains_hz, where)
    return refs


def _trials_mvc(
    paths: dict[str, Path], mains_hz: float | None, where: str
) -> npt.NDArray[np.float64]:
    """(11,) MVC reference [V] of the trials ``muscle → file``; a DatasetError naming
    ``where`` when a file is unreadable or a trial flat."""
    try:
        return compute_mvc({m: load_recording(p) for m, p in paths.items()}, mains_hz).mvc
    except (RecordingError, SignalError, OSError, ValueError) as exc:
        raise DatasetError(f"{where}: {exc}") from exc


def folder_mvc(folder: Path, mains_hz: float | None) -> npt.NDArray[np.float64]:
    """The MVC reference of one calibration stored as the dashboard's wizard stores it: a
    folder of ``mvc_{muscle}.npz`` trials (``recordings/patient_<id>/mvc_<stamp>/``). A
    muscle without a trial (skipped) is estimated as the wizard estimates it
    (:func:`~myoreach.signal.mvc_reference.compute_mvc`).

    Returns:
        (11,) MVC reference [V].

    Raises:
        DatasetError: no such folder, no trial in it, or an unreadable or flat trial.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise DatasetError(f"MVC trials: {folder} is not a directory")
    paths = {m: folder / f"mvc_{m}.npz" for m in CHANNEL_NAMES}
    paths = {m: p for m, p in paths.items() if p.is_file()}
    if not paths:
        names = ", ".join(f"mvc_{m}.npz" for m in CHANNEL_NAMES[:2])
        raise DatasetError(f"no MVC trial ({names}, ...) in {folder}")
    return _trials_mvc(paths, mains_hz, f"MVC trials in {folder}")


def recordings_mvc(
    data_dir: Path, recordings: Iterable[Recording], mains_hz: float | None
) -> dict[Session, npt.NDArray[np.float64]]:
    """:func:`protocol_mvc` of every session the ``recordings`` come from.

    Raises:
        DatasetError: as :func:`protocol_mvc`.
    """
    return protocol_mvc(data_dir, ((r.subject, r.date_group) for r in recordings), mains_hz)


def recording_mvc(
    rec: Recording, refs: dict[Session, npt.NDArray[np.float64]]
) -> npt.NDArray[np.float64]:
    """The MVC reference of ``rec``'s session.

    Raises:
        DatasetError: ``refs`` has no reference of that session.
    """
    key = (rec.subject, rec.date_group)
    if key not in refs:
        raise DatasetError(
            f"no MVC reference of subject {rec.subject}, date group {rec.date_group}"
        )
    return refs[key]


def perturb_references(
    refs: dict[Session, npt.NDArray[np.float64]], sigma: float, seed: int = 0
) -> dict[Session, npt.NDArray[np.float64]]:
    """The references each multiplied by ``exp(N(0, sigma))`` per channel and session: MVC
    trials that miss the true maximum (a patient's effort varies from day to day), for
    measuring how much a model depends on reliable MVC. Sessions are drawn in sorted order, so
    a seed gives the same errors whatever the order of ``refs``.

    Raises:
        DatasetError: ``sigma`` negative or not finite.
    """
    if not (np.isfinite(sigma) and sigma >= 0.0):
        raise DatasetError(f"the MVC error sigma must be finite and >= 0, got {sigma}")
    rng = np.random.default_rng(seed)
    return {k: refs[k] * np.exp(rng.normal(0.0, sigma, refs[k].shape)) for k in sorted(refs)}


def normalise_windows(
    windows: npt.NDArray[np.floating[Any]], mvc: npt.ArrayLike
) -> npt.NDArray[np.float32]:
    """Rescale each channel of ``windows`` (n_windows, n_channels, length) [V] so that its MVC
    reference ``mvc`` (n_channels,) [V] becomes :data:`REFERENCE_MVC_V`: float32, fraction of
    MVC × :data:`REFERENCE_MVC_V` [V].

    Raises:
        SignalError: a bad MVC vector (wrong length, not finite, not positive).
    """
    w = np.asarray(windows)
    ref = check_mvc(mvc, w.shape[1])
    return (w * (REFERENCE_MVC_V / ref)[None, :, None]).astype(np.float32)
