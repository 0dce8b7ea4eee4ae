"""The virtual-patient commands, run through typer (real files, real model)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import typer
from typer.testing import CliRunner

from myoreach.channels import CHANNEL_NAMES
from myoreach.cli.bench import bench_app
from myoreach.cli.patient_cmd import register
from myoreach.recording import load_recording


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    a = typer.Typer(pretty_exceptions_enable=False)
    a.add_typer(bench_app, name="bench")
    register(a)
    return a


def test_musculo_json_gives_mean_activation_by_muscle_and_a_plot(
    app: typer.Typer, tmp_path: Path
) -> None:
    args = ["musculo", "--movement", "elbow-flexion", "--load-kg", "5", "--json"]
    res = CliRunner().invoke(app, [*args, "--out", str(tmp_path), "--dt", "0.05"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert list(doc["mean_activation"]) == list(CHANNEL_NAMES)
    assert max(doc["mean_activation"], key=doc["mean_activation"].get) == "biceps_brachii"
    assert Path(doc["plot"]).stat().st_size > 10_000


def test_musculo_rejects_unknown_movement(app: typer.Typer, tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["musculo", "--movement", "squat", "--out", str(tmp_path)])
    assert res.exit_code == 1
    assert "must be one of" in res.stderr and "Traceback" not in res.output


def test_synth_protocol_writes_the_requested_recordings(app: typer.Typer, tmp_path: Path) -> None:
    args = ["synth-protocol", "--subject", "4", "--out", str(tmp_path), "--dates", "2"]
    res = CliRunner().invoke(app, [*args, "--levels", "25", "--regions", "M", "--no-mvc"])
    assert res.exit_code == 0, res.output
    rec = load_recording(tmp_path / "S04_D2_M_25N.npz")
    assert rec.subject == 4 and rec.force_level == 25.0
    assert not (tmp_path / "mvc").exists()


@pytest.mark.parametrize(
    "extra",
    [
        ["--regions", "X"],
        ["--levels", "5,abc"],
        ["--dates", "0"],
        ["--levels", "100"],
        ["--side", "middle"],
    ],
)
def test_synth_protocol_bad_options_exit_nonzero(
    app: typer.Typer, tmp_path: Path, extra: list[str]
) -> None:
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["synth-protocol", "--subject", "1", "--out", str(out), *extra])
    assert res.exit_code == 1
    assert "error" in res.stderr and "Traceback" not in res.output
    assert not out.exists()


@pytest.mark.slow
def test_musculo_polar_writes_one_figure_per_region(app: typer.Typer, tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["musculo-polar", "--out", str(tmp_path), "--n-angles", "16"])
    assert res.exit_code == 0, res.output
    for region in "LMR":
        assert (tmp_path / f"musculo_polar_{region}.png").stat().st_size > 10_000


def test_bench_synth_prints_real_time_factor(app: typer.Typer) -> None:
    res = CliRunner().invoke(app, ["bench", "synth", "--seconds", "1"])
    assert res.exit_code == 0, res.output
    assert "real time" in res.stdout
