"""Online = offline: a held-out protocol recording through the real relay and host, its
decisions next to the offline decisions of the same model on the same windows.

The live side is the station's chain without the robot: a relay process and a host process
(preloaded with the virtual patient's registered model, exactly as ``myoreach up`` starts
it) and this process as the sensor, publishing the recording in 50-sample chunks paced at
``speed`` times real time, and as a listener collecting the host's intents. The offline
side is the evaluation path, written independently of the host's streaming code: the whole
recording preprocessed at once (:func:`myoreach.signal.preprocess`), cut into windows
(:func:`myoreach.signal.sliding_windows`), classified in one batch, post-processed by the
batch rules (:func:`myoreach_models.postprocess.reject_low_confidence`,
:func:`~myoreach_models.postprocess.majority_vote`).

Both are scored on the same windows: those whose samples all carry one cue and that start
at least the protocol's settle time after the latest cue change (the subject's reaction and
force ramp, see :func:`myoreach_models.datasets.synthetic.recordings_windows`). The
held-out recording is the virtual patient's protocol on another day (``date_group`` 2: the
sensors put on again), never seen in training (day 1).
"""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from myoreach import protocol as p
from myoreach.channels import N_CLASSES
from myoreach.live.host_pipeline import FLAT_RMS_V, REST_CLASS, HostConfig, IntentModel
from myoreach.recording import Recording

#: The virtual patient's model is trained on day 1; the held-out recording is of this day.
HELD_OUT_DATE_GROUP: Final[int] = 2
#: Samples per published chunk (25 ms at 2 kHz, the window increment).
CHUNK_SAMPLES: Final[int] = 50
#: Two probabilities closer than this are a tie: float rounding may pick either class.
TIE_MARGIN: Final[float] = 1e-6


class LiveAccuracyError(RuntimeError):
    """The measurement could not be made (a process did not start, intents went missing)."""


@dataclass(frozen=True)
class Decisions:
    """Decisions of one recording's windows, in stream order.

    Attributes:
        end_index: ``(n,)`` sample index of each window's last sample.
        proba: ``(n, 9)`` class probabilities by label 0..8.
        cls: ``(n,)`` post-processed class of each window.
    """

    end_index: npt.NDArray[np.int64]
    proba: npt.NDArray[np.float64]
    cls: npt.NDArray[np.int64]


def scored_windows(
    label: npt.NDArray[np.integer[Any]],
    end_index: npt.NDArray[np.int64],
    window: int,
    settle_samples: int,
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.int64]]:
    """Which windows are scored, and their labels.

    Args:
        label: ``(n_samples,)`` cue of every sample.
        end_index: ``(n,)`` last sample of each window.
        window: window length [samples].
        settle_samples: a window must start this many samples after the latest cue change
            (the recording's start counts as one).

    Returns:
        ``(n,)`` mask of the windows whose samples all carry one cue and that start settled,
        and ``(n,)`` the cue at each window's last sample.
    """
    lab = np.asarray(label, dtype=np.int64)
    start = end_index - (window - 1)
    changes = np.flatnonzero(lab[1:] != lab[:-1]) + 1
    # index of the latest change at or before each sample (0 = the recording's start)
    latest = np.concatenate([[0], changes])
    last_change_before_end = latest[np.searchsorted(latest, end_index, side="right") - 1]
    last_change_before_start = latest[np.searchsorted(latest, start, side="right") - 1]
    pure = last_change_before_end == last_change_before_start
    settled = start - last_change_before_start >= settle_samples
    return pure & settled, lab[end_index]


def offline_decisions(rec: Recording, model: IntentModel, config: HostConfig) -> Decisions:
    """The model's decisions on every window of ``rec``, computed in one batch.

    Args:
        rec: the recording (``emg`` ``(n_samples, n_channels)`` [V]).
        model: the classifier (the host's, with any MVC scaling it applies).
        config: the host's settings (window, increment, representation, post-processing).
    """
    from myoreach.signal import preprocess, sliding_windows
    from myoreach_models.postprocess import (
        majority_vote,
        reject_low_confidence,
        rejected_to_rest,
    )

    pre = preprocess(rec.emg, config.preprocess, config.mvc)
    source = pre.filtered if config.representation == "filtered" else pre.envelope
    windows = np.asarray(sliding_windows(source, config.window, config.increment))
    classes = np.asarray(model.classes_, dtype=np.int64)
    proba = np.asarray(model.predict_proba(windows.astype(np.float32)), dtype=np.float64)
    flat = np.sqrt(np.mean(np.square(windows, dtype=np.float64), axis=2)).max(axis=1)
    proba[flat < FLAT_RMS_V] = np.where(classes == REST_CLASS, 1.0, 0.0)
    picked = reject_low_confidence(proba, classes, config.threshold)
    cls = majority_vote(rejected_to_rest(picked, REST_CLASS), config.vote_k)
    full = np.zeros((proba.shape[0], N_CLASSES))
    full[:, classes] = proba
    ends = (config.window - 1) + config.increment * np.arange(proba.shape[0], dtype=np.int64)
    return Decisions(ends, full, np.asarray(cls, dtype=np.int64))


def matched(
    live: Decisions, offline: Decisions
) -> tuple[npt.NDArray[np.int64], npt.NDArray[np.intp], npt.NDArray[np.intp]]:
    """The windows both sides decided: ``(m,)`` their last samples' indices, and where each is
    in ``live`` and in ``offline``."""
    common, i_live, i_off = np.intersect1d(live.end_index, offline.end_index,
                                           return_indices=True)  # fmt: skip
    return common, i_live, i_off


def compare(
    live: Decisions,
    offline: Decisions,
    label: npt.NDArray[np.integer[Any]],
    window: int,
    settle_samples: int,
) -> dict[str, Any]:
    """Agreement and accuracy of the live and the offline decisions on the same windows.

    Windows are matched by their last sample's index; a window only one side has is
    counted (``missing_live`` / ``extra_live``), never scored.

    Returns:
        A report: ``windows`` (matched), ``missing_live``, ``extra_live``, ``agreement``
        (fraction of matched windows with the same class), ``disagreements_not_ties``
        (different classes where the offline top two probabilities are more than
        :data:`TIE_MARGIN` apart), ``max_abs_proba_diff``, ``scored`` (windows scored),
        ``offline_accuracy``, ``live_accuracy``, ``accuracy_difference`` (live - offline).
    """
    common, i_live, i_off = matched(live, offline)
    lc, oc = live.cls[i_live], offline.cls[i_off]
    lp, op = live.proba[i_live], offline.proba[i_off]
    top2 = np.sort(op, axis=1)[:, -2:] if op.shape[0] else np.zeros((0, 2))
    tie = (top2[:, 1] - top2[:, 0]) <= TIE_MARGIN
    differ = lc != oc
    scored, truth = scored_windows(label, common, window, settle_samples)
    n_scored = int(scored.sum())

    def accuracy(cls: npt.NDArray[np.int64]) -> float | None:
        return float(np.mean(cls[scored] == truth[scored])) if n_scored else None

    off_acc, live_acc = accuracy(oc), accuracy(lc)
    return {
        "windows": int(common.size),
        "missing_live": int(offline.end_index.size - common.size),
        "extra_live": int(live.end_index.size - common.size),
        "agreement": float(np.mean(~differ)) if common.size else None,
        "disagreements": int(differ.sum()),
        "disagreements_not_ties": int((differ & ~tie).sum()),
        "max_abs_proba_diff": float(np.abs(lp - op).max()) if common.size else None,
        "scored": n_scored,
        "offline_accuracy": off_acc,
        "live_accuracy": live_acc,
        "accuracy_difference": None if off_acc is None or live_acc is None
        else live_acc - off_acc,
    }  # fmt: skip


def held_out_recording(grid: Any, region: str = "M", date_group: int = HELD_OUT_DATE_GROUP
                       ) -> Recording:  # fmt: skip
    """The virtual patient's isometric protocol (85 s, rest and the 8 directions at its
    training force) on another day than its model's training data."""
    from myoreach.live.virtual_model import VIRTUAL_LEVEL
    from myoreach.patient.protocol import ProtocolSynthesizer

    synth = ProtocolSynthesizer(subject=1, seed=0, grid=grid)
    return synth.isometric(VIRTUAL_LEVEL, region, date_group)


async def publish_recording(peer: Any, rec: Recording, speed: float) -> int:
    """Publish ``rec`` on the ``emg`` topic in :data:`CHUNK_SAMPLES` chunks, chunk ``k``
    no earlier than its last sample's time / ``speed`` after the start; samples sent."""
    t0 = time.monotonic()
    n = rec.n_samples
    for first in range(0, n, CHUNK_SAMPLES):
        block = rec.emg[first : first + CHUNK_SAMPLES]
        delay = t0 + (first + block.shape[0]) / (rec.fs * speed) - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
        chunk = p.EmgChunk.from_array(
            block, source="replay", fs=rec.fs, first_index=first, t_first=time.monotonic()
        )
        peer.publish(chunk)
        await asyncio.sleep(0)
    return n


async def collect_live(
    url: str,
    token: str,
    rec: Recording,
    config: HostConfig,
    speed: float,
    say: Callable[[str], None],
    host_ready_s: float = 120.0,
) -> tuple[Decisions, int]:
    """Stream ``rec`` to the relay at ``url`` as the sensor and collect the host's intents
    until the last window's (or 10 s + the stream's length without one).

    Returns:
        The live decisions, and the number of samples sent.
    """
    from myoreach.live.peer import Peer

    # as a recorder: the relay queues every intent for it in order (a viewer, role "api" or
    # "dashboard", keeps only the newest of a stream)
    listener = Peer(url, "recorder", token, name="live-accuracy",
                    subscribe=["intent", "presence"], timeout_s=5.0)  # fmt: skip
    sensor = Peer(url, "sensor", token, name="live-accuracy-sensor", subscribe=[], timeout_s=5.0)
    n_windows = (rec.n_samples - config.window) // config.increment + 1
    last_end = config.window - 1 + (n_windows - 1) * config.increment
    got: dict[int, p.Intent] = {}
    last_in = asyncio.Event()

    async def listen() -> None:
        while True:
            msg = await listener.recv()
            if isinstance(msg, p.Intent):
                got[msg.window_end_index] = msg
                if msg.window_end_index == last_end:
                    last_in.set()

    async with asyncio.TaskGroup() as tg:
        tasks = [tg.create_task(listener.run()), tg.create_task(sensor.run())]
        tasks.append(tg.create_task(listen()))
        try:
            await listener.wait_connected(10)
            await sensor.wait_connected(10)
            async with asyncio.timeout(host_ready_s):
                while not listener.alive("host"):
                    await asyncio.sleep(0.05)
            say(f"streaming {rec.duration:.0f} s of EMG at {speed:g}x real time")
            sent = await publish_recording(sensor, rec, speed)
            await sensor.drain()
            with contextlib.suppress(TimeoutError):
                async with asyncio.timeout(10.0 + rec.duration / speed):
                    await last_in.wait()
            await asyncio.sleep(0.5)  # intents still on their way behind the last one
        finally:
            for t in tasks:
                t.cancel()
    ends = np.array(sorted(got), dtype=np.int64)
    proba = np.array([got[e].probabilities for e in ends], dtype=np.float64).reshape(-1, N_CLASSES)
    cls = np.array([got[e].cls for e in ends], dtype=np.int64)
    return Decisions(ends, proba, cls), sent


@dataclass(frozen=True)
class LiveAccuracyRequest:
    """What to measure.

    Attributes:
        data_dir: station data directory (models, caches, logs; created if missing).
        database_url: SQLAlchemy URL of the station database.
        speed: replay speed (1 = real time, as an amplifier streams).
        region: workspace region of the held-out recording (``L``, ``M``, ``R``).
        date_group: day of the held-out recording (the model is trained on day 1).
        plot_dir: write the confusion matrix and the decision timeline here (PNG).
    """

    data_dir: Path
    database_url: str
    speed: float = 1.0
    region: str = "M"
    date_group: int = HELD_OUT_DATE_GROUP
    plot_dir: Path | None = None


async def run_live_accuracy(req: LiveAccuracyRequest, say: Callable[[str], None]
                            ) -> dict[str, Any]:  # fmt: skip
    """Measure: prepare the station (virtual patient and model), start relay and host,
    stream the held-out recording, compare with the offline decisions.

    Raises:
        LiveAccuracyError: ``speed`` not positive, ``date_group`` 1 (the training day), a
            process that did not start, or no intent at all.
    """
    from myoreach.live.patient_models import PatientPipelines
    from myoreach.live.processes import READY_LINE, grid_cache
    from myoreach.live.session_runner import prepare_station, private_station
    from myoreach.live.settings import LiveSettings
    from myoreach.live.supervisor import ChildStartError
    from myoreach.live.virtual_source import load_or_build_grid
    from myoreach.signal import PreprocessConfig
    from myoreach.storage import make_engine
    from myoreach_models.datasets.synthetic import training_settle

    if not req.speed > 0:
        raise LiveAccuracyError(f"speed must be > 0, got {req.speed}")
    if req.date_group == 1:
        raise LiveAccuracyError("date group 1 is the model's training day: not held out")
    settings = LiveSettings(data_dir=req.data_dir, database_url=req.database_url)
    settings.ensure_data_dir()
    patient_id = await asyncio.to_thread(prepare_station, req.data_dir, req.database_url, say)
    grid = await asyncio.to_thread(load_or_build_grid, grid_cache(settings))
    say(f"held-out recording: region {req.region}, day {req.date_group}")
    rec = await asyncio.to_thread(held_out_recording, grid, req.region, req.date_group)
    config = HostConfig(preprocess=PreprocessConfig(notch_hz=settings.mains_hz))
    engine = make_engine(req.database_url)
    try:
        prepared = await asyncio.to_thread(
            PatientPipelines(engine, req.data_dir / "models", config).prepare, patient_id
        )
    finally:
        engine.dispose()
    model = prepared.models.models["M"]
    offline = await asyncio.to_thread(offline_decisions, rec, model, prepared.pipeline.config)

    sup, url, token = private_station(req.data_dir, req.database_url, "live-accuracy",
                                      "live_accuracy")  # fmt: skip
    try:
        say("starting relay and host")
        await sup.start("relay", ["relay"], ready_line="relay listening")
        await sup.start("host", ["host-process", "--patient-id", str(patient_id)],
                        ready_line=READY_LINE, timeout=120.0)  # fmt: skip
        live, sent = await collect_live(url, token, rec,
                                        prepared.pipeline.config, req.speed, say)  # fmt: skip
    except ChildStartError as exc:
        raise LiveAccuracyError(str(exc)) from exc
    finally:
        await sup.stop_all(order=("host", "relay"))
    if live.end_index.size == 0:
        raise LiveAccuracyError("the host published no intent (see its log in "
                                f"{sup.log_dir})")  # fmt: skip
    settle = round(training_settle([rec]) * rec.fs)
    report = compare(live, offline, rec.label, config.window, settle)
    report.update({
        "model_id": prepared.models.model_ids["M"],
        "region": req.region,
        "date_group": req.date_group,
        "speed": req.speed,
        "samples_sent": sent,
        "recording_s": rec.duration,
        "settle_s": settle / rec.fs,
        "per_class": per_class(live, offline, rec.label, config.window, settle),
        "confusion_live": confusion(live, rec.label, config.window, settle).tolist(),
    })  # fmt: skip
    if req.plot_dir is not None:
        report["plots"] = [str(f) for f in plot(req.plot_dir, live, offline, rec, report)]
    return report


def confusion(
    decisions: Decisions,
    label: npt.NDArray[np.integer[Any]],
    window: int,
    settle_samples: int,
) -> npt.NDArray[np.int64]:
    """``(9, 9)`` counts of the scored windows: cued class in rows, decided in columns."""
    from sklearn.metrics import confusion_matrix

    scored, truth = scored_windows(label, decisions.end_index, window, settle_samples)
    return np.asarray(confusion_matrix(truth[scored], decisions.cls[scored],
                                       labels=list(range(N_CLASSES))), dtype=np.int64)  # fmt: skip


def plot(
    out_dir: Path, live: Decisions, offline: Decisions, rec: Recording, report: Mapping[str, Any]
) -> list[Path]:
    """The live confusion matrix and the timeline of cue, live and offline decisions."""
    from myoreach_models.plots import plot_confusion, plot_decision_timeline

    labels = ["rest", *(str(c) for c in range(1, N_CLASSES))]
    acc = report["live_accuracy"]
    what = f"day {report['date_group']}, region {report['region']}"
    files = [plot_confusion(report["confusion_live"], labels,
                            f"live chain, {what}: accuracy {acc:.3f}",
                            Path(out_dir) / "live_accuracy_confusion.png")]  # fmt: skip
    common, i_live, i_off = matched(live, offline)
    files.append(plot_decision_timeline(
        common / rec.fs, np.asarray(rec.label)[common],
        {"live (relay + host)": live.cls[i_live], "offline (batch)": offline.cls[i_off]},
        f"decisions, {what}: agreement {report['agreement']:.4f}",
        Path(out_dir) / "live_accuracy_timeline.png",
    ))  # fmt: skip
    return files


def per_class(
    live: Decisions,
    offline: Decisions,
    label: npt.NDArray[np.integer[Any]],
    window: int,
    settle_samples: int,
) -> Mapping[str, dict[str, float | int]]:
    """Per cued class: scored windows and the live and offline accuracy on them."""
    common, i_live, i_off = matched(live, offline)
    scored, truth = scored_windows(label, common, window, settle_samples)
    out: dict[str, dict[str, float | int]] = {}
    for c in np.unique(truth[scored]):
        m = scored & (truth == c)
        out[str(int(c))] = {
            "windows": int(m.sum()),
            "live": float(np.mean(live.cls[i_live][m] == c)),
            "offline": float(np.mean(offline.cls[i_off][m] == c)),
        }
    return out
