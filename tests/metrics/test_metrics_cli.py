"""``myoreach metrics``, ``myoreach paths`` and ``myoreach bench metrics`` on real files."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from myoreach.cli import metrics_cmd
from myoreach.cli.bench import bench_app
from myoreach.metrics import compute_metrics
from myoreach.metrics.trajectory_csv import write_trajectory_csv
from myoreach.tasks import get_path

app = typer.Typer()
metrics_cmd.register(app)
app.add_typer(bench_app, name="bench")
runner = CliRunner()

C = np.array([0.0, -0.525])


def _circle_csv(tmp_path: Path, extra: bool = False) -> tuple[Path, np.ndarray, np.ndarray]:
    t = np.arange(0, 601) / 60.0
    th = np.pi / 2 - 2 * np.pi * t / 10.0
    xy = C + 0.105 * np.column_stack([np.cos(th), np.sin(th)])
    f = tmp_path / "traj.csv"
    if extra:
        rows = ["fx,t,y,x,note"] + [
            f"1.5,{ti:.12g},{y:.12g},{x:.12g},ok" for ti, (x, y) in zip(t, xy, strict=True)
        ]
        f.write_text("\n".join(rows) + "\n")
    else:
        write_trajectory_csv(f, t, xy)
    return f, t, xy


def test_metrics_json_matches_library(tmp_path: Path) -> None:
    f, t, xy = _circle_csv(tmp_path)
    res = runner.invoke(app, ["metrics", "--path", "circle", str(f)])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    ref = compute_metrics(t, xy, get_path("circle")).as_dict()
    assert d.keys() == ref.keys()
    for k, v in ref.items():
        if isinstance(v, float):
            assert d[k] == pytest.approx(v, rel=1e-6), k
        else:
            assert d[k] == v, k
    assert d["range_error"] == pytest.approx(0.005 * np.sqrt(601 / 600) / (0.2 * np.pi), rel=1e-3)


def test_metrics_extra_columns_any_order_and_plot(tmp_path: Path) -> None:
    f, _, _ = _circle_csv(tmp_path, extra=True)
    png = tmp_path / "traj.png"
    res = runner.invoke(app, ["metrics", "--path", "circle", "--plot", str(png), str(f)])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert d["n_samples"] == 601
    assert d["smoothness"] == pytest.approx(1.0, abs=1e-4)
    assert png.stat().st_size > 10_000


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("t,x\n0,0\n1,0\n2,0\n", "missing column(s) y"),
        ("t,x,y\n0,0,0\n1,abc,0\n2,0,0\n", ":3: non-numeric value"),
        ("t,x,y\n0,0,0\n1,0,0\n", "at least 3 samples, got 2"),
        ("t,x,y\n0,0,0\n1,0,0\n1,0.1,0\n", "strictly increasing"),
        ("t,x,y\n0,0,0\n2,0,0\n1,0.1,0\n", "strictly increasing"),
        ("t,x,y\n0,0,0\n1,nan,0\n2,0,0\n", "finite"),
        ("t,x,y\n0,0,0\n1,0\n2,0,0\n", "too few fields"),
        ("", "empty file"),
    ],
)
def test_malformed_csv(tmp_path: Path, content: str, message: str) -> None:
    f = tmp_path / "bad.csv"
    f.write_text(content)
    res = runner.invoke(app, ["metrics", "--path", "sine1", str(f)])
    assert res.exit_code == 1
    assert res.stdout == ""
    assert message in res.stderr
    assert res.stderr.startswith("error: ")
    assert res.stderr.count("\n") == 1  # one line
    assert "Traceback" not in res.output


def test_missing_file_and_bad_path_name(tmp_path: Path) -> None:
    res = runner.invoke(app, ["metrics", "--path", "circle", str(tmp_path / "nope.csv")])
    assert res.exit_code == 1
    assert "no such file" in res.stderr
    f, _, _ = _circle_csv(tmp_path)
    res = runner.invoke(app, ["metrics", "--path", "square", str(f)])
    assert res.exit_code == 2  # usage error from the option's choices
    assert "square" in res.stderr


def test_lowpass_option(tmp_path: Path) -> None:
    f, _, _ = _circle_csv(tmp_path)
    res = runner.invoke(app, ["metrics", "--path", "circle", "--lowpass", "3", str(f)])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["smoothness"] > 0.95  # filter edges: a little below 1
    res = runner.invoke(app, ["metrics", "--path", "circle", "--lowpass", "100", str(f)])
    assert res.exit_code == 1
    assert "cut-off" in res.stderr
    assert res.stderr.count("\n") == 1


def test_per_reach(tmp_path: Path) -> None:
    f, _, _ = _circle_csv(tmp_path)
    res = runner.invoke(app, ["metrics", "--path", "circle", "--per-reach", str(f)])
    assert res.exit_code == 1
    assert "--per-reach needs --path co-ptp" in res.stderr
    # Out and back along leg 1 only: reach 1 is scored, the others have no samples.
    s = np.concatenate([np.linspace(0, 0.1, 61), np.linspace(0.1, 0.0, 61)[1:]])
    write_trajectory_csv(f, np.arange(s.size) / 60.0, C + np.column_stack([0 * s, s]))
    res = runner.invoke(app, ["metrics", "--path", "co-ptp", "--per-reach", str(f)])
    assert res.exit_code == 0, res.output
    d = json.loads(res.stdout)
    assert sorted(d["reaches"]) == [str(k) for k in range(1, 9)]
    assert d["reaches"]["1"]["normalized_path_length"] == pytest.approx(1.0, abs=1e-9)
    assert d["reaches"]["1"]["range_error"] == pytest.approx(0.0, abs=1e-12)
    assert d["reaches"]["5"] is None
    assert d["normalized_path_length"] == pytest.approx(0.2 / 1.6)


def test_binary_file(tmp_path: Path) -> None:
    f = tmp_path / "bin.csv"
    f.write_bytes(b"\xff\xfe\x00\x81" * 20)
    res = runner.invoke(app, ["metrics", "--path", "circle", str(f)])
    assert res.exit_code == 1
    assert "not a text CSV" in res.stderr


def test_paths_plot(tmp_path: Path) -> None:
    png = tmp_path / "paths.png"
    res = runner.invoke(app, ["paths", "--plot", str(png)])
    assert res.exit_code == 0, res.output
    assert "co-ptp" in res.stdout
    assert "1.600000" in res.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bench_metrics_runs_small() -> None:
    res = runner.invoke(app, ["bench", "metrics", "--minutes", "0.05", "--repeats", "1"])
    assert res.exit_code == 0, res.output
    assert "compute_metrics" in res.stdout
    assert "125" in res.stdout


@pytest.mark.slow
def test_console_script_malformed_file_no_traceback(tmp_path: Path) -> None:
    # The installed entry point (imports every command module: ~10 s).
    exe = Path(sys.executable).parent / "myoreach"
    bad = tmp_path / "bad.csv"
    bad.write_text("t,x,y\n0,0,0\n")
    res = subprocess.run(
        [str(exe), "metrics", "--path", "circle", str(bad)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert res.returncode == 1
    assert res.stdout == ""
    assert "Traceback" not in res.stderr
    assert res.stderr.startswith("error: ")
    assert "at least 3 samples" in res.stderr
    assert res.stderr.strip().count("\n") == 0
