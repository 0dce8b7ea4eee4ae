"""Test data written straight into the database, as the live pipeline would."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import UTC, date, datetime, timedelta

import numpy as np
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from myoreach.services.care_teams import assign
from myoreach.services.consents import ConsentFields, record_consent
from myoreach.storage import (
    IntentRow,
    Patient,
    RobotSample,
    SessionEvent,
    TrainingSession,
    Trial,
    TrialMetrics,
    User,
    make_emg_chunk,
)


def add_patient(
    db: sessionmaker[Session],
    code: str,
    team: tuple[str, ...] = ("clin",),
    scopes: tuple[str, ...] = ("treatment", "data_export"),
) -> int:
    """A patient with a consent to ``scopes`` (treatment and the export of their data by
    default), on the care team of the accounts named ``team`` (the test server's clinician
    by default)."""
    with db() as s:
        p = Patient(code=code, age=40, sex="female")
        s.add(p)
        s.commit()
        record_consent(s, p.id, ConsentFields(date(2026, 1, 5), scopes), actor="test")
        for name in team:
            user = s.scalar(select(User).where(User.username == name))
            assert user is not None, name
            assign(s, p.id, user.id, "test")
        return p.id


def metrics_row(
    smoothness: float, rd: float, npl: float, sparc: float, acc: float | None
) -> TrialMetrics:
    return TrialMetrics(
        smoothness=smoothness,
        range_deviation=rd,
        normalized_path_length=npl,
        sparc=sparc,
        n_speed_peaks=3,
        movement_time=10.0,
        mean_speed=0.05,
        max_speed=0.1,
        classifier_accuracy=acc,
    )


def add_session(
    db: sessionmaker[Session],
    patient_id: int,
    *,
    path: str = "circle",
    mode: str = "open-loop",
    started: datetime | None = None,
    trial_metrics: list[TrialMetrics] | None = None,
    status: str = "completed",
) -> int:
    started = started or datetime(2026, 3, 1, 10, 0, tzinfo=UTC)
    with db() as s:
        ses = TrainingSession(
            patient_id=patient_id,
            mode=mode,
            path=path,
            status=status,
            started_at=started,
            ended_at=started + timedelta(minutes=5),
        )
        s.add(ses)
        s.flush()
        for i, m in enumerate(trial_metrics or []):
            t = Trial(
                session_id=ses.id,
                index=i,
                path=path,
                status="completed",
                started_at=started + timedelta(seconds=1 + 2 * i),
                ended_at=started + timedelta(seconds=2 + 2 * i),
            )
            t.metrics = m
            s.add(t)
        s.commit()
        return ses.id


@dataclass
class SeededTimeSeries:
    emg: np.ndarray  # (n, 11) float32 [V]
    robot: list[tuple[float, float, float]]  # (t, x, y)
    intents: list[tuple[float, int]]  # (t, class)
    chunk: int


def add_time_series(
    db: sessionmaker[Session],
    session_id: int,
    seconds: float = 2.5,
    fs: float = 2000.0,
    chunk: int = 200,
    seed: int = 0,
) -> SeededTimeSeries:
    """EMG (uniform ±2 mV), robot samples at 60 Hz, intents at 20 Hz, a few events."""
    rng = np.random.default_rng(seed)
    n = int(seconds * fs)
    emg = rng.uniform(-2e-3, 2e-3, size=(n, 11)).astype(np.float32)
    robot = []
    intents = []
    with db() as s:
        for k, start in enumerate(range(0, n, chunk)):
            s.add(
                make_emg_chunk(
                    emg[start : start + chunk], seq=k, t0=start / fs, fs=fs, session_id=session_id
                )
            )
        for i in range(int(seconds * 60)):
            t = i / 60.0
            x, y = 0.1 * np.cos(t), -0.525 + 0.1 * np.sin(t)
            robot.append((t, float(x), float(y)))
            s.add(
                RobotSample(
                    session_id=session_id,
                    t=t,
                    x=float(x),
                    y=float(y),
                    vx=0.01,
                    vy=-0.02,
                    fx=1.5,
                    fy=-0.5,
                    intent=(i // 30) % 9,
                    safety_state="ok",
                )
            )
        for i in range(int(seconds * 20)):
            t = i / 20.0
            cls = (i // 10) % 9
            intents.append((t, cls))
            probs = [0.0] * 9
            probs[cls] = 1.0
            s.add(
                IntentRow(
                    session_id=session_id,
                    t=t,
                    intent_class=cls,
                    probabilities=probs,
                    intensity=0.5,
                    applied=True,
                )
            )
        s.add(
            SessionEvent(
                session_id=session_id, t=0.25, kind="calibration_done", payload={"ok": True}
            )
        )
        s.commit()
    return SeededTimeSeries(emg=emg, robot=robot, intents=intents, chunk=chunk)
