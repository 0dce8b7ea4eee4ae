"""The paper's session table through the live chain: response times by hand, the comparison
with the paper, and one row through the real processes."""

from __future__ import annotations

import asyncio
import json
import math
from pathlib import Path

import numpy as np
import pytest

from myoreach.live.session_report import (
    SessionReportError,
    SessionReportRequest,
    beats_paper,
    intent_response_times,
    response_times,
    run_session_report,
)
from myoreach.tasks import get_path


def _walk(path_name: str, holds: dict[int, float], speed: float = 0.05, fs: float = 60.0):
    """A handle that waits ``holds[k]`` s before leg ``k`` of the path (between corners),
    then moves along it at ``speed``: states t (n,), xy (n, 2), v (n, 2)."""
    from myoreach.tasks.tracker import corner_arcs

    path = get_path(path_name)
    ends = corner_arcs(path)
    t, xy, v = [], [], []
    now, s = 0.0, 0.0

    def at(arc: float) -> np.ndarray:
        return np.array([np.interp(arc, path.arc, path.points[:, i]) for i in (0, 1)])

    for k, end in enumerate(ends[:3]):  # the first three legs are enough
        for _ in range(round(holds.get(k, 0.0) * fs)):
            t.append(now), xy.append(at(s)), v.append(np.zeros(2))
            now += 1 / fs
        while s < end - 1e-9:
            s2 = min(end, s + speed / fs)
            d = (at(s2) - at(s)) * fs
            t.append(now), xy.append(at(s)), v.append(d)
            s, now = s2, now + 1 / fs
    return np.array(t), np.array(xy), np.array(v)


def test_response_times_are_the_waits_before_each_leg():
    # CO-PTP: out 0.1 m to a target, back to the centre, out to the next one
    t, xy, v = _walk("co-ptp", {0: 0.5, 1: 0.3, 2: 0.8})
    r = response_times(t, xy, v, "co-ptp")
    # the pass's start, then each corner the handle reached (within 1 cm: 0.2 s early at
    # 0.05 m/s, the last 1 cm of the leg before it)
    assert r == pytest.approx([0.5, 0.3 + 0.2, 0.8 + 0.2], abs=2.5 / 60)


def test_a_handle_moving_the_wrong_way_has_not_responded():
    t = np.arange(0, 2, 1 / 60)
    xy = np.tile(get_path("sine2").points[0], (t.size, 1))
    v = np.zeros((t.size, 2))
    v[t > 0.5] = (-0.05, 0.0)  # away from the path, left
    v[t > 1.2] = (0.03, -0.04)  # along sine2's start: right and down
    (only,) = response_times(t, xy, v, "sine2")
    assert only == pytest.approx(1.2, abs=1.5 / 60)
    assert response_times(t, xy, np.zeros_like(v), "sine2") == []  # never answered


def test_the_chains_response_runs_from_the_patients_intent_change_to_moving_that_way():
    t = np.arange(0, 4, 0.01)
    v = np.zeros((t.size, 2))
    v[(t >= 0.35) & (t < 1.5)] = (0.06, 0.0)  # right (class 3) from 0.35 s
    v[(t >= 1.5) & (t < 1.72)] = (0.02, 0.0)  # slowing down...
    v[(t >= 1.72) & (t < 2.2)] = (0.005, 0.0)  # ...below 1 cm/s at 1.72 s
    v[t >= 2.9] = (0.0, 0.05)  # forward (class 1) from 2.9 s
    changes = [[0.1, 3], [1.5, 0], [2.5, 1], [3.95, 5]]
    r = intent_response_times(changes, t, v)
    # right 0.25 s after the change, at rest 0.22 s after, forward 0.4 s after; the last
    # change (back, 5) is never answered before the states end
    assert r == pytest.approx([0.25, 0.22, 0.4], abs=0.011)
    # a change the handle already follows, and one outside the states, are not responses
    assert intent_response_times([[1.0, 3], [9.0, 1]], t, v) == []


def test_better_than_the_paper_means_higher_lambda_s_and_d_and_lambda_l_nearer_one():
    def row(s, d, length, paper=(0.5, 0.3, 1.27)):
        keys = ("smoothness", "range_deviation", "normalized_path_length")
        return {"ours": dict(zip(keys, (s, d, length), strict=True)),
                "paper": dict(zip(keys, paper, strict=True))}  # fmt: skip

    assert beats_paper([row(0.6, 0.9, 1.1)]) == {
        "smoothness": True, "range_deviation": True, "normalized_path_length": True}
    # 0.8 is farther from 1 than the paper's 1.27? no: 0.2 < 0.27, still better
    assert beats_paper([row(0.6, 0.9, 0.8)])["normalized_path_length"] is True
    worse = beats_paper([row(0.6, 0.9, 1.1), row(0.4, 0.2, 1.3)])
    assert worse == {"smoothness": False, "range_deviation": False,
                     "normalized_path_length": False}  # fmt: skip
    no_paper = beats_paper([row(0.6, 0.9, 1.1, paper=(0.5, 0.3, None))])
    assert no_paper["normalized_path_length"] is None


@pytest.mark.slow
def test_one_row_through_the_real_processes(tmp_path: Path):
    out = tmp_path / "report"
    req = SessionReportRequest(tmp_path, f"sqlite:///{tmp_path / 'station.db'}", out,
                               rows=(("open-loop", "sine2"),), passes=2)  # fmt: skip
    r = asyncio.run(run_session_report(req, print))
    print((out / "table.md").read_text())
    (row,) = r["rows"]
    assert row["completed"] == 2 and [q["status"] for q in row["passes"]] == ["completed"] * 2
    ours = row["ours"]
    # the handle went the whole path, driven by the classified EMG alone (open loop)
    assert 0.0 < ours["smoothness"] <= 1.0 and 0.0 < ours["range_deviation"] <= 1.0
    assert 1.0 <= ours["normalized_path_length"] < 2.0
    for q in row["passes"]:
        assert all(math.isfinite(x) for x in q["metrics"].values())
    # the paper's sine row and the ideal ceiling beside ours
    assert row["paper"]["smoothness"] == 0.48 and row["ideal"]["smoothness"] > 0.8
    # every pass starts with a response; the chain cannot answer before the patient reacts
    assert row["response_s"]["n"] >= 2 and row["response_s"]["p50"] > 0.05
    # the chain's own, from the virtual patient's intent changes stored with the session: at
    # least the EMG window's fill, well under the reaction-inclusive response
    chain = row["chain_response_s"]
    assert chain["n"] >= 2 and 0.02 < chain["p50"] < row["response_s"]["p50"]
    assert json.loads((out / "metrics.json").read_text())["rows"][0]["session_id"] == row[
        "session_id"
    ]
    assert "| open-loop | sine2 | 2/2 |" in (out / "table.md").read_text()
    assert (out / "open-loop_sine2.png").stat().st_size > 10_000


@pytest.mark.slow
def test_several_virtual_patients_each_on_a_station_of_its_own(tmp_path: Path):
    """Two seeds: two simulated persons, each with its own code, model and station run; the
    row pools their passes and keeps each one's means."""
    from sqlalchemy import create_engine, select

    from myoreach.storage import Patient, TrainingSession

    out = tmp_path / "report"
    db = f"sqlite:///{tmp_path / 'station.db'}"
    req = SessionReportRequest(tmp_path, db, out, rows=(("open-loop", "sine2"),), passes=1,
                               seeds=(0, 2))  # fmt: skip
    r = asyncio.run(run_session_report(req, print))
    (row,) = r["rows"]
    assert r["seeds"] == [0, 2] and set(row["by_seed"]) == {"0", "2"}
    assert [q["seed"] for q in row["passes"]] == [0, 2] and row["completed"] == 2
    first, second = row["session_ids"]
    engine = create_engine(db)
    with engine.connect() as c:
        codes = dict(c.execute(
            select(TrainingSession.id, Patient.code).join(Patient)
            .where(TrainingSession.id.in_([first, second]))
        ).all())  # fmt: skip
    engine.dispose()
    assert codes == {first: "VIRTUAL-1", second: "VIRTUAL-1-S2"}
    a, b = (row["by_seed"][k]["smoothness"] for k in ("0", "2"))
    assert a != b  # two persons, two movements
    lo, hi = row["spread"]["smoothness"]
    assert lo == min(a, b) and hi == max(a, b) and lo <= row["ours"]["smoothness"] <= hi
    assert set(r["beats_paper_each_seed"]) == {"0", "2"}
    assert "Virtual patients (seeds) 0, 2" in (out / "table.md").read_text()
    with pytest.raises(SessionReportError, match="distinct"):
        asyncio.run(run_session_report(SessionReportRequest(tmp_path, db, out, seeds=(1, 1)),
                                       print))  # fmt: skip
