"""Headless simulation and the ``myoreach simulate`` contract."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from myoreach.tasks import DEFAULT_WORKSPACE, get_path
from myoreach_sim.cli import register
from myoreach_sim.controller import Mode
from myoreach_sim.ideal_intents import IdealIntentSource
from myoreach_sim.simulate import CSV_HEADER, run_simulation, summarize

app = typer.Typer()
register(app)
runner = CliRunner()


def test_run_simulation_rejects_a_too_short_duration():
    with pytest.raises(ValueError, match="at least"):
        run_simulation(Mode.OPEN_LOOP, get_path("circle"), 0.01)


def test_ideal_source_points_along_the_circle():
    path = get_path("circle")
    source = IdealIntentSource(path)
    first = source(path.start)
    assert first.cls == 3  # clockwise from the forward point: heading right (+x)
    np.testing.assert_allclose(np.linalg.norm(first.direction), 1.0)
    assert not first.done


@pytest.mark.parametrize("mode", [Mode.OPEN_LOOP, Mode.CLOSED_LOOP])
def test_short_runs_stay_inside_and_under_the_speed_limit(mode):
    path = get_path("sine2")
    log = run_simulation(mode, path, 3.0, seed=1)
    summary = summarize(log, path)
    assert DEFAULT_WORKSPACE.contains_points(log.xy).all()
    assert summary["workspace_violations"] == 0
    assert summary["protective_stops"] == 0
    assert 0.05 < summary["max_tcp_speed"] < 0.25
    # it follows the path: within 1.5 cm all along
    assert path.distance(log.xy).max() < 0.015
    assert np.diff(log.t) == pytest.approx(np.full(log.t.size - 1, 0.008))
    assert set(np.unique(log.intent)) <= set(range(9))


def test_cli_writes_the_csv_and_prints_the_metrics(tmp_path):
    out = tmp_path / "run.csv"
    plot = tmp_path / "run.png"
    result = runner.invoke(
        app,
        [
            "simulate",
            "--mode",
            "closed-loop",
            "--path",
            "circle",
            "--intents",
            "ideal",
            "--duration",
            "2",
            "--out",
            str(out),
            "--seed",
            "3",
            "--plot",
            str(plot),
        ],
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout.strip().splitlines()[-1])
    for key in (
        "smoothness",
        "range_deviation",
        "normalized_path_length",
        "max_tcp_speed",
        "workspace_violations",
        "protective_stops",
    ):
        assert key in summary
    assert summary["workspace_violations"] == 0
    with out.open() as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == CSV_HEADER
    data = np.array(rows[1:], dtype=float)
    rate = (data.shape[0] - 1) / (data[-1, 0] - data[0, 0])
    assert rate >= 60.0
    assert data[-1, 0] == pytest.approx(2.0)
    assert plot.stat().st_size > 10_000


@pytest.mark.parametrize("mode", ["open-loop", "closed-loop"])
def test_cli_stop_intents_at_brings_the_handle_to_rest(tmp_path, mode):
    out = tmp_path / "stop.csv"
    result = runner.invoke(
        app,
        [
            "simulate",
            "--mode",
            mode,
            "--path",
            "sine1",
            "--duration",
            "2.5",
            "--stop-intents-at",
            "1.5",
            "--out",
            str(out),
        ],
    )
    assert result.exit_code == 0, result.output
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    t, speed = data[:, 0], np.hypot(data[:, 3], data[:, 4])
    assert speed[(t > 1.0) & (t < 1.5)].min() > 0.03  # moving before the stop
    assert speed[t >= 2.0].max() < 1e-3


@pytest.mark.parametrize(
    "args",
    [
        ["--duration", "-1"],
        ["--duration", "nan"],
        ["--duration", "0.01"],
        ["--stop-intents-at", "-2"],
        ["--path", "square"],
        ["--mode", "fast"],
        ["--intents", "emg"],
    ],
)
def test_cli_rejects_bad_arguments(tmp_path, args):
    out = tmp_path / "bad.csv"
    result = runner.invoke(app, ["simulate", "--out", str(out), *args])
    assert result.exit_code != 0
    assert not out.exists()
    assert "Traceback" not in result.output


COMPLETION_TIME = {"circle": 11.0, "co-ptp": 26.0, "sine1": 15.0, "sine2": 10.0}


@pytest.mark.slow
@pytest.mark.parametrize("mode", [Mode.OPEN_LOOP, Mode.CLOSED_LOOP])
@pytest.mark.parametrize("path_name", ["circle", "co-ptp", "sine1", "sine2"])
def test_every_path_completes_inside_the_workspace_under_the_speed_limit(mode, path_name):
    path = get_path(path_name)
    log = run_simulation(mode, path, COMPLETION_TIME[path_name], seed=0)
    summary = summarize(log, path)
    assert summary["path_completed"]
    assert summary["workspace_violations"] == 0
    assert summary["protective_stops"] == 0
    assert summary["max_tcp_speed"] < 0.25
    assert summary["range_deviation"] > 0.99
    assert 0.9 < summary["normalized_path_length"] < 1.1
    assert path.distance(log.xy).max() < 0.015
