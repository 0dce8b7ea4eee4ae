"""``myoreach preprocess`` and ``myoreach bench signal`` on real files, through typer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from myoreach.channels import CHANNEL_NAMES
from myoreach.cli import signal_cmd
from myoreach.cli.bench import bench_app
from myoreach.recording import Recording, save_recording
from myoreach.signal.benchmark import run_signal_benchmark, synthetic_emg


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    root = typer.Typer(pretty_exceptions_enable=False)
    root.add_typer(bench_app, name="bench")
    signal_cmd.register(root)
    return root


@pytest.fixture()
def recording(tmp_path: Path) -> Path:
    emg = synthetic_emg(3.0, len(CHANNEL_NAMES), 2000.0).astype(np.float32)
    path = tmp_path / "rec.npz"
    save_recording(path, Recording(emg=emg, label=np.zeros(emg.shape[0], dtype=np.int8)))
    return path


def test_preprocess_writes_the_stage_figure(
    app: typer.Typer, recording: Path, tmp_path: Path
) -> None:
    out = tmp_path / "fig" / "stages.png"
    res = CliRunner().invoke(
        app, ["preprocess", str(recording), "--out", str(out), "--channel", "biceps_brachii",
              "--start", "0.5", "--duration", "2"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "biceps_brachii: 4000 samples at 2000 Hz" in res.output
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_preprocess_default_output_name(app: typer.Typer, recording: Path) -> None:
    res = CliRunner().invoke(app, ["preprocess", str(recording), "--notch", "0", "--steady"])
    assert res.exit_code == 0, res.output
    assert (recording.parent / "rec_stages.png").stat().st_size > 10_000


def test_preprocess_real_dataset_trial(
    app: typer.Typer, contraction_intensity_dir: Path, tmp_path: Path
) -> None:
    out = tmp_path / "s1.png"
    args = ["preprocess", str(contraction_intensity_dir / "S1.npz"), "--trial", "5",
            "--notch", "60", "--out", str(out)]  # fmt: skip
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "at 1000 Hz" in res.output and out.exists()


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--channel", "nose"], "unknown channel"),
        (["--channel", "11"], "channel index must be in 0..10"),
        (["--start", "10"], "outside"),
        (["--duration", "-1"], "outside"),
        (["--high", "1500"], "must be below Nyquist"),
        (["--trial", "2"], "only to multi-trial"),
    ],
)
def test_preprocess_bad_options_exit_1_without_traceback(
    app: typer.Typer, recording: Path, extra: list[str], message: str
) -> None:
    res = CliRunner().invoke(app, ["preprocess", str(recording), *extra])
    assert res.exit_code == 1
    assert message in res.output
    assert "Traceback" not in res.output
    assert not (recording.parent / "rec_stages.png").exists()


def test_preprocess_bad_files(
    app: typer.Typer, tmp_path: Path, contraction_intensity_dir: Path
) -> None:
    res = CliRunner().invoke(app, ["preprocess", str(tmp_path / "missing.npz")])
    assert res.exit_code == 1 and "no such file" in res.output
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a zip")
    res = CliRunner().invoke(app, ["preprocess", str(junk)])
    assert res.exit_code == 1 and "cannot read recording" in res.output
    res = CliRunner().invoke(app, ["preprocess", str(contraction_intensity_dir / "S1.npz")])
    assert res.exit_code == 1 and "--trial" in res.output


def test_bench_signal_prints_the_table(app: typer.Typer) -> None:
    res = CliRunner(env={"COLUMNS": "250"}).invoke(
        app, ["bench", "signal", "--seconds", "0.2", "--channels", "3", "--chunk", "100"]
    )
    assert res.exit_code == 0, res.output
    for case in ("StreamingPreprocessor, 100-sample chunks", "extract_signal_features"):
        assert case in res.output
    res = CliRunner().invoke(app, ["bench", "signal", "--seconds", "0"])
    assert res.exit_code == 1 and "must be positive" in res.output


def test_benchmark_cases_and_baselines() -> None:
    results = run_signal_benchmark(seconds=0.2, n_channels=2, fs=1000.0, chunk_sizes=(25,))
    names = {r.name for r in results}
    assert len(results) == 6
    for r in results:
        assert r.wall_seconds > 0 and r.seconds_of_signal == 0.2
        assert r.baseline is None or r.baseline in names
    stream = next(r for r in results if r.name.startswith("StreamingPreprocessor"))
    assert stream.calls == 8 and stream.unit == "chunk"  # 200 samples / 25


def test_filter_response_figure_and_table(app: typer.Typer, tmp_path: Path) -> None:
    out = tmp_path / "resp.png"
    args = ["filter-response", "--out", str(out), "--fs", "1000", "--notch", "60"]
    res = CliRunner(env={"COLUMNS": "200"}).invoke(app, args)
    assert res.exit_code == 0, res.output
    assert out.read_bytes()[:4] == b"\x89PNG"
    assert "-3.01" in res.output  # both band edges are -3 dB points
    res = CliRunner().invoke(app, ["filter-response", "--out", str(out), "--fs", "800"])
    assert res.exit_code == 1 and "Nyquist" in res.output and "Traceback" not in res.output
