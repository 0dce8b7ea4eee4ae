"""Online = offline: the live chain (real relay and host processes) decides what the offline
evaluation of the same model decides on the same windows."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from myoreach.live.live_accuracy import (
    Decisions,
    LiveAccuracyRequest,
    compare,
    run_live_accuracy,
    scored_windows,
)


def test_scored_windows_are_pure_and_settled_by_hand() -> None:
    # cue: 10 samples rest, 10 samples class 3, 10 rest; windows of 4 samples, hop 2
    label = np.array([0] * 10 + [3] * 10 + [0] * 10)
    ends = np.arange(3, 30, 2)  # 3, 5, ..., 29
    mask, truth = scored_windows(label, ends, window=4, settle_samples=2)
    # a window [s, s+3] is pure if it does not straddle 10 or 20, settled if s is >= 2 after
    # (starts 2, 4, 6 / 12, 14, 16 / 22, 24, 26: the first of each cue is not settled)
    # the latest change at or before s (0, 10 or 20)
    expected = []
    for e in ends:
        s = e - 3
        change = max(c for c in (0, 10, 20) if c <= s)
        pure = all(label[i] == label[s] for i in range(s, e + 1))
        expected.append(pure and s - change >= 2)
    assert mask.tolist() == expected
    assert mask.sum() == 9 and truth.tolist() == label[ends].tolist()


def _decisions(cls: list[int]) -> Decisions:
    n = len(cls)
    proba = np.zeros((n, 9))
    proba[np.arange(n), cls] = 0.9
    proba[np.arange(n), (np.asarray(cls) + 1) % 9] = 0.1
    return Decisions(449 + 50 * np.arange(n, dtype=np.int64), proba, np.asarray(cls, np.int64))


def test_compare_counts_a_shifted_live_stream_as_disagreement() -> None:
    label = np.repeat(np.array([0, 1, 0, 2], np.int8), 1000)
    truth = label[449 + 50 * np.arange(72)]
    offline = _decisions(truth.tolist())
    same = compare(offline, offline, label, 450, 0)
    assert same["agreement"] == 1.0 and same["offline_accuracy"] == 1.0
    # the host 20 windows (1 s) behind the stream, as after lost chunks
    shifted = _decisions([int(truth[0])] * 20 + truth[:-20].tolist())
    r = compare(shifted, offline, label, 450, 0)
    assert r["disagreements_not_ties"] > 0 and r["agreement"] < 1.0
    assert r["live_accuracy"] < r["offline_accuracy"]
    # a window the host never answered is counted, not scored
    partial = Decisions(offline.end_index[1:], offline.proba[1:], offline.cls[1:])
    assert compare(partial, offline, label, 450, 0)["missing_live"] == 1


@pytest.mark.slow
def test_the_live_chain_decides_what_the_offline_evaluation_decides(tmp_path: Path) -> None:
    req = LiveAccuracyRequest(tmp_path, f"sqlite:///{tmp_path / 'station.db'}", speed=2.0,
                              plot_dir=tmp_path / "plots")  # fmt: skip
    r = asyncio.run(run_live_accuracy(req, print))
    print(json.dumps({k: v for k, v in r.items() if k != "confusion_live"}, indent=1))
    n_windows = (170_000 - 450) // 50 + 1  # 85 s at 2 kHz, windows of 450, hop 50
    assert r["samples_sent"] == 170_000
    assert r["windows"] == n_windows and r["missing_live"] == 0 and r["extra_live"] == 0
    # the same decision on every window, up to float ties
    assert r["disagreements_not_ties"] == 0
    assert r["max_abs_proba_diff"] < 1e-6
    assert abs(r["accuracy_difference"]) <= r["disagreements"] / r["scored"]
    # the decisions mean something: far above the 1/9 of chance, every class scored
    assert r["live_accuracy"] > 0.6 and len(r["per_class"]) == 9
    assert np.sum(r["confusion_live"]) == r["scored"]
    assert all(Path(f).stat().st_size > 10_000 for f in r["plots"])


def test_the_command_refuses_a_bad_region_and_day(tmp_path: Path) -> None:
    env = {**os.environ, "MYOREACH_DATA_DIR": str(tmp_path)}
    myoreach = str(Path(sys.executable).parent / "myoreach")
    cases = ((["--region", "X"], "--region must be L, M or R"), (["--day", "1"], "--day"))
    for args, text in cases:
        r = subprocess.run(
            [myoreach, "bench", "live-accuracy", *args],
            capture_output=True, text=True, env=env, timeout=120,
        )  # fmt: skip
        assert r.returncode == 2, r.stderr
        assert text in r.stdout + r.stderr
    assert not (tmp_path / "myoreach.db").exists()  # nothing was made
