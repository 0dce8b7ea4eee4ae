"""EDF+ export of a session's raw EMG (pyedflib), streamed from the database.

Signals: one per EMG channel, labelled with the muscle name (at most 16 characters, see
:func:`edf_label`), physical unit µV, 1-s data records (shorter when many annotations need
room), 16-bit samples scaled to each channel's range. Annotations: changes of the
classified intent, pass starts and ends, and the session events, at their session times.

The samples keep their true times: each stored chunk is placed at its ``t0`` (seconds since
the session start, on the sample clock), so EMG the recorder never received (a gap it
stored) is a stretch of zeros in the file, announced by an annotation with its onset and
duration ("EMG not recorded: N samples"), and every annotation after it stays on time.

The file is written to a temporary file in two passes over the EMG chunks (range, then
samples), each holding one page of chunks and one data record in memory, then streamed to
the client and deleted.
"""

from __future__ import annotations

import math
import os
import tempfile
import warnings
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyedflib
from sqlalchemy.orm import Session

from myoreach.channels import CHANNEL_NAMES
from myoreach.services.export.rows import iter_events, iter_intents, session_trials
from myoreach.storage import TrainingSession, Trial, iter_emg_chunks
from myoreach.tasks import DIRECTION_NAMES

#: EDF label length limit [characters].
EDF_LABEL_LEN = 16
_ABBREVIATIONS = {
    "posterior": "post",
    "anterior": "ant",
    "middle": "mid",
    "latissimus": "lat",
    "pectoralis": "pect",
}
#: Volts to the exported physical unit (µV).
_UV_PER_V = 1e6
#: Most annotation signals edflib allows.
_MAX_ANNOTATION_SIGNALS = 64
#: Longest annotation text written [characters].
_MAX_ANNOTATION_CHARS = 80
#: Data record durations tried, longest first [s].
_RECORD_DURATIONS = (1.0, 0.5, 0.25, 0.2, 0.1, 0.05, 0.02, 0.01)


class ExportError(ValueError):
    """The session's data cannot be exported in the requested format."""


def edf_label(name: str) -> str:
    """The EDF signal label of a channel: the name itself when it fits in 16 characters,
    else its words abbreviated (``posterior_deltoid`` → ``post_deltoid``), else cut."""
    if len(name) <= EDF_LABEL_LEN:
        return name
    short = "_".join(_ABBREVIATIONS.get(w, w) for w in name.split("_"))
    return short[:EDF_LABEL_LEN]


def session_channel_names(session: TrainingSession, n_channels: int) -> list[str]:
    """Channel names of a session's EMG: ``station["channel_names"]`` when the live pipeline
    recorded them, else the paper's 11 muscles, else ``ch0``, ``ch1``..."""
    names = session.station.get("channel_names") if isinstance(session.station, dict) else None
    if isinstance(names, list) and len(names) == n_channels:
        return [str(n) for n in names]
    if n_channels == len(CHANNEL_NAMES):
        return list(CHANNEL_NAMES)
    return [f"ch{i}" for i in range(n_channels)]


@dataclass
class _Scan:
    n_samples: int
    """Samples per channel on the file's timeline (recorded + gaps)."""
    n_channels: int
    fs: float
    t0: float
    lo: np.ndarray
    hi: np.ndarray
    gaps: list[tuple[float, int]]
    """(onset [s] from the first sample, samples missing) of each gap."""


def _placed(db: Session, session_id: int, batch: int) -> Iterator[tuple[int, np.ndarray, int]]:
    """(samples missing before it, its samples, block seq) of each chunk on the timeline
    that starts at the first chunk's ``t0``: a chunk whose ``t0`` lies later than the
    previous one's end follows a gap; samples overlapping the previous chunk are dropped."""
    pos = 0
    t_first: float | None = None
    fs = 0.0
    for block in iter_emg_chunks(db, session_id=session_id, batch=batch):
        if t_first is None:
            t_first, fs = block.t0, block.fs
        start = round((block.t0 - t_first) * fs) if fs > 0 else pos
        data = block.data
        if start < pos:
            data = data[pos - start :]
            start = pos
        yield start - pos, data, block.seq
        pos = start + data.shape[0]


def _scan(db: Session, session_id: int, batch: int) -> _Scan:
    n = 0
    n_channels = 0
    fs = 0.0
    t0 = 0.0
    lo = hi = np.zeros(0)
    gaps: list[tuple[float, int]] = []
    first = True
    for block in iter_emg_chunks(db, session_id=session_id, batch=1):
        n_channels, fs, t0 = block.data.shape[1], block.fs, block.t0
        break
    else:
        raise ExportError("no EMG recorded for this session")
    if fs != round(fs):
        raise ExportError(f"EDF export needs an integer sampling rate, got {fs} Hz")
    lo = np.full(n_channels, np.inf)
    hi = np.full(n_channels, -np.inf)
    for missing, data, seq in _placed(db, session_id, batch):
        if data.shape[1] != n_channels:
            raise ExportError(f"EMG chunk {seq} changes the channel count")
        if missing and not first:
            gaps.append((n / fs, missing))
        first = False
        n += missing
        if data.shape[0]:
            np.minimum(lo, data.min(axis=0), out=lo)
            np.maximum(hi, data.max(axis=0), out=hi)
        n += data.shape[0]
    for block in iter_emg_chunks(db, session_id=session_id, batch=batch):
        if block.fs != fs:
            raise ExportError(f"EMG chunk {block.seq} changes the sampling rate")
    if gaps:
        np.minimum(lo, 0.0, out=lo)  # the zeros written for the gaps
        np.maximum(hi, 0.0, out=hi)
    return _Scan(n, n_channels, fs, t0, lo, hi, gaps)


def _physical_range(lo_v: float, hi_v: float) -> tuple[int, int]:
    """Integer µV bounds enclosing [lo_v, hi_v] V (EDF stores them in 8 characters)."""
    lo = math.floor(lo_v * _UV_PER_V) - 1
    hi = math.ceil(hi_v * _UV_PER_V) + 1
    if len(str(lo)) > 8 or len(str(hi)) > 8:
        raise ExportError("EMG amplitude too large for EDF (|x| >= 10 V)")
    return lo, hi


def event_text(kind: str, payload: object) -> str:
    """One line for an event: the kind, then what says most about it (pass index, status,
    reason...)."""
    d = payload if isinstance(payload, dict) else {}
    if kind in ("trial_start", "trial_end", "trial_result") and "index" in d:
        extra = d.get("status") or d.get("path") or ""
        return f"{kind} {d['index']} {extra}".strip()
    parts = [f"event {kind}"]
    for key in ("status", "state", "command", "reason", "detail", "role", "by"):
        value = d.get(key)
        if isinstance(value, str | int) and not isinstance(value, bool) and value != "":
            parts.append(str(value))
    return " ".join(parts)[:_MAX_ANNOTATION_CHARS]


def _trial_times(session: TrainingSession, trial: Trial) -> list[tuple[float, str]]:
    """The pass's start and end in session time [s]: its own (``t_start``, ``t_end``), or,
    for rows stored before those were kept, its wall-clock times from the session's start."""
    out = []
    for t, at, what in (
        (trial.t_start, trial.started_at, "start"),
        (trial.t_end, trial.ended_at, "end"),
    ):
        if t is not None:
            out.append((t, what))
        elif at is not None and session.started_at is not None:
            out.append(((at - session.started_at).total_seconds(), what))
    return out


def _annotations(
    db: Session, session: TrainingSession, scan: _Scan, duration: float, page: int
) -> list[tuple[float, float, str]]:
    """(onset [s] from the first EMG sample, duration [s] or -1, text), inside the
    recording, by onset."""
    t0 = scan.t0
    out: list[tuple[float, float, str]] = []
    last_class: int | None = None
    for t, cls, *_ in iter_intents(db, session.id, page):
        if cls != last_class:
            name = DIRECTION_NAMES[cls] if 0 <= cls < len(DIRECTION_NAMES) else str(cls)
            out.append((t - t0, -1.0, f"intent {cls} {name}"))
            last_class = cls
    trial_events = False
    for t, kind, payload in iter_events(db, session.id, page):
        if kind == "data_gap":
            continue  # the gaps of the file itself are annotated from the samples below
        out.append((t - t0, -1.0, event_text(kind, payload)))
        trial_events |= kind in ("trial_start", "trial_end")
    if not trial_events:  # rows stored without pass events: the passes' own times
        for trial in session_trials(db, session.id):
            for at, what in _trial_times(session, trial):
                out.append((at - t0, -1.0, f"trial {trial.index} {what}"))
    for onset, missing in scan.gaps:
        out.append((onset, missing / scan.fs, f"EMG not recorded: {missing} samples"))
    return sorted(a for a in out if 0.0 <= a[0] < duration)


def write_session_edf(
    db: Session, session: TrainingSession, path: Path, batch: int = 16, page: int = 5000
) -> int:
    """Write the EMG of ``session`` to an EDF+ file at ``path``; return the samples per
    channel written (the last data record is zero-padded to the record length: 1 s, or
    shorter when the annotations need more records).

    Raises:
        ExportError: no EMG, inconsistent chunks, or a non-integer sampling rate.
    """
    scan = _scan(db, session.id, batch)
    fs = int(scan.fs)
    labels = [edf_label(n) for n in session_channel_names(session, scan.n_channels)]
    if len(set(labels)) != len(labels):
        labels = [f"{lab[:12]}_{i}" for i, lab in enumerate(labels)]
    # Annotation onsets are kept to the 1-s grid's length; shorter records only add room.
    annotations = _annotations(db, session, scan, math.ceil(scan.n_samples / fs), page)
    record_s, n_annot_signals = _record_layout(fs, scan.n_samples, len(annotations))
    spr = round(fs * record_s)
    n_records = math.ceil(scan.n_samples / spr)
    capacity = n_records * n_annot_signals - 1
    if len(annotations) > capacity:
        annotations = [
            *annotations[: capacity - 1],
            (annotations[capacity - 1][0], -1.0, "annotations truncated"),
        ]
    headers: list[dict[str, str | int | float | None]] = []
    for ch, label in enumerate(labels):
        lo, hi = _physical_range(float(scan.lo[ch]), float(scan.hi[ch]))
        headers.append(
            {
                "label": label,
                "dimension": "uV",
                "sample_frequency": fs,
                "physical_min": lo,
                "physical_max": hi,
                "digital_min": -32768,
                "digital_max": 32767,
                "transducer": "sEMG",
                "prefilter": "",
            }
        )
    writer = pyedflib.EdfWriter(str(path), scan.n_channels, file_type=pyedflib.FILETYPE_EDFPLUS)
    try:
        writer.setSignalHeaders(headers)
        writer.set_number_of_annotation_signals(n_annot_signals)
        if record_s != 1.0:
            with warnings.catch_warnings():  # "forcing a record duration": intended here
                warnings.simplefilter("ignore", UserWarning)
                writer.setDatarecordDuration(record_s)
        start = session.started_at or session.created_at
        if start is not None:
            writer.setStartdatetime(start.replace(tzinfo=None, microsecond=0))
        writer.setEquipment("MyoReach")
        record = np.zeros((spr, scan.n_channels), dtype=np.float64)
        fill = 0
        for missing, data, _ in _placed(db, session.id, batch):
            for part in (missing, data):
                n = part if isinstance(part, int) else part.shape[0]
                pos = 0
                while pos < n:  # a gap is written as zeros, one record at a time
                    take = min(spr - fill, n - pos)
                    record[fill : fill + take] = (
                        0.0 if isinstance(part, int) else (part[pos : pos + take])
                    )
                    fill += take
                    pos += take
                    if fill == spr:
                        _write_record(writer, record)
                        fill = 0
        if fill:
            record[fill:] = 0.0
            _write_record(writer, record)
        for onset, duration, text in annotations:
            writer.writeAnnotation(onset, duration, text)
    finally:
        writer.close()
    return scan.n_samples


def _record_layout(fs: int, n_samples: int, n_annotations: int) -> tuple[float, int]:
    """(data record duration [s], annotation signals) with room for every annotation.

    edflib stores one annotation per annotation signal per data record, at most 64 signals;
    1-s records are used unless the annotations need more records (shorter ones)."""
    layout = (1.0, _MAX_ANNOTATION_SIGNALS)
    for record_s in _RECORD_DURATIONS:
        spr = fs * record_s
        if abs(spr - round(spr)) > 1e-9 or round(spr) < 1:
            continue
        n_records = math.ceil(n_samples / round(spr))
        signals = 1 + math.ceil(n_annotations / n_records)
        layout = (record_s, min(signals, _MAX_ANNOTATION_SIGNALS))
        if signals <= _MAX_ANNOTATION_SIGNALS:
            break
    return layout


def _write_record(writer: pyedflib.EdfWriter, record: np.ndarray) -> None:
    flat = np.ascontiguousarray((record * _UV_PER_V).T).ravel()
    if writer.blockWritePhysicalSamples(flat) < 0:
        raise OSError("pyedflib failed to write a data record")


def edf_temp_file(directory: Path | None = None) -> Path:
    """A new empty temporary file path for an EDF export."""
    fd, name = tempfile.mkstemp(prefix="myoreach-export-", suffix=".edf", dir=directory)
    os.close(fd)
    return Path(name)


def iter_file_and_delete(path: Path, chunk_bytes: int = 64 * 1024) -> Iterator[bytes]:
    """Yield the bytes of ``path`` in chunks, then delete the file (also when abandoned)."""
    try:
        with path.open("rb") as fh:
            while chunk := fh.read(chunk_bytes):
                yield chunk
    finally:
        path.unlink(missing_ok=True)
