"""Progress over several sessions, and its PNG chart."""

from __future__ import annotations

import io
from datetime import UTC, datetime, timedelta

import httpx
import matplotlib.image
import numpy as np
import pytest

from .conftest import LiveServer
from .seed import add_patient, add_session, metrics_row

DAY0 = datetime(2026, 4, 1, 9, 0, tzinfo=UTC)


@pytest.fixture(scope="module")
def progress_patient(live: LiveServer) -> tuple[int, list[int]]:
    pid = add_patient(live.db, "PROG-1")
    sids = []
    # circle / open-loop on days 0, 1, 3: two trials each, means below
    for day, (s1, s2) in zip((0, 1, 3), ((0.4, 0.6), (0.55, 0.65), (0.7, 0.8)), strict=True):
        sids.append(
            add_session(
                live.db,
                pid,
                started=DAY0 + timedelta(days=day),
                trial_metrics=[
                    metrics_row(s1, 0.8 + day * 0.02, 1.30 - day * 0.05, -3.0 + day * 0.2, 0.90),
                    metrics_row(s2, 0.8 + day * 0.02, 1.30 - day * 0.05, -3.0 + day * 0.2, None),
                ],
            )
        )
    # one sine1 / closed-loop session: a series of its own, no trend
    add_session(
        live.db,
        pid,
        path="sine1",
        mode="closed-loop",
        started=DAY0,
        trial_metrics=[metrics_row(0.3, 0.7, 1.2, -4.0, 0.8)],
    )
    # a session without metrics does not appear
    add_session(live.db, pid, started=DAY0 + timedelta(days=5))
    return pid, sids


def test_progress_series_and_trend(clin: httpx.Client, progress_patient) -> None:
    pid, sids = progress_patient
    r = clin.get(f"/api/v1/patients/{pid}/progress")
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["patient_id"] == pid
    assert [(s["path"], s["mode"]) for s in body["series"]] == [
        ("circle", "open-loop"),
        ("sine1", "closed-loop"),
    ]
    circle, sine = body["series"]
    assert [p["session_id"] for p in circle["points"]] == sids
    assert [p["n_trials"] for p in circle["points"]] == [2, 2, 2]
    assert [p["smoothness"] for p in circle["points"]] == pytest.approx([0.5, 0.6, 0.75])
    assert [p["sparc"] for p in circle["points"]] == pytest.approx([-3.0, -2.8, -2.4])
    assert [p["classifier_accuracy"] for p in circle["points"]] == pytest.approx([0.9] * 3)
    assert circle["points"][0]["date"].startswith("2026-04-01T09:00:00")
    # least-squares slope through (0, .5), (1, .6), (3, .75): hand-computed
    # x̄ = 4/3, ȳ = 0.6166..; Sxy = 0.3833.., Sxx = 4.6666.. -> 0.082142857 per day
    sm = circle["trend"]["smoothness"]
    assert sm["slope_per_day"] == pytest.approx(0.0821428571)
    assert sm["change"] == pytest.approx(0.25) and sm["improving"] is True
    assert circle["trend"]["sparc"]["slope_per_day"] == pytest.approx(0.2)
    assert circle["trend"]["range_deviation"]["improving"] is True
    npl = circle["trend"]["normalized_path_length"]
    assert npl["slope_per_day"] == pytest.approx(-0.05) and npl["improving"] is True
    acc = circle["trend"]["classifier_accuracy"]
    assert acc["slope_per_day"] == pytest.approx(0.0, abs=1e-12) and acc["improving"] is None
    assert len(sine["points"]) == 1
    assert sine["trend"]["smoothness"] == {"slope_per_day": None, "change": None, "improving": None}
    assert np.polyfit([0, 1, 3], [0.5, 0.6, 0.75], 1)[0] == pytest.approx(sm["slope_per_day"])


def test_progress_png(clin: httpx.Client, progress_patient) -> None:
    pid, _ = progress_patient
    r = clin.get(f"/api/v1/patients/{pid}/progress.png")
    assert r.status_code == 200
    assert r.headers["content-type"] == "image/png"
    assert r.content[:8] == b"\x89PNG\r\n\x1a\n"
    img = matplotlib.image.imread(io.BytesIO(r.content), format="png")
    assert img.shape[:2] == (800, 640)  # 8 x 10 in at 80 dpi
    assert img[..., :3].std() > 0.05  # something was drawn


def test_progress_of_patient_without_sessions(clin: httpx.Client, live: LiveServer) -> None:
    pid = add_patient(live.db, "PROG-EMPTY")
    assert clin.get(f"/api/v1/patients/{pid}/progress").json() == {"patient_id": pid, "series": []}
    assert clin.get(f"/api/v1/patients/{pid}/progress.png").status_code == 200
