"""``myoreach preprocess`` (filter a recording, plot the stages), ``myoreach filter-response``
(the chain's frequency response) and ``myoreach bench signal`` (throughput)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, NoReturn

import numpy as np
import typer
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from myoreach.cli.bench import bench_app


def _err() -> Console:
    return Console(stderr=True, soft_wrap=True)


def _out() -> Console:
    return Console()


def _fail(message: str) -> NoReturn:
    _err().print(f"[red]error:[/red] {message}", markup=True, highlight=False)
    raise typer.Exit(code=1)


def _load(path: Path, trial: int | None) -> tuple[np.ndarray, float, tuple[str, ...], str, str]:
    """(emg (n_samples, n_channels), fs [Hz], channel names, title, unit) of a project
    recording [V], or of one trial of a ContractionIntensity-style ``S{n}.npz`` (needs
    ``--trial``; recorder units)."""
    from myoreach.recording import RecordingError, load_recording

    if not path.is_file():
        _fail(f"{path}: no such file")
    try:
        with np.load(path, allow_pickle=False) as z:
            is_dataset = {"files", "start", "stop", "emg", "fs"} <= set(z.files)
            if is_dataset:
                if trial is None:
                    _fail(f"{path} holds {len(z['files'])} trials: choose one with --trial")
                if not 0 <= trial < len(z["files"]):
                    _fail(f"--trial must be in 0..{len(z['files']) - 1}, got {trial}")
                emg = np.asarray(z["emg"][z["start"][trial] : z["stop"][trial]])
                names = tuple(f"ch{c}" for c in range(emg.shape[1]))
                title = f"{path.name}: {z['files'][trial]}"
                return emg, float(z["fs"]), names, title, "a.u."
        rec = load_recording(path)
    except (OSError, ValueError, KeyError, RecordingError) as exc:
        _fail(f"{path}: cannot read recording: {exc}")
    if trial is not None:
        _fail("--trial applies only to multi-trial dataset files")
    return rec.emg, rec.fs, rec.channel_names, f"{path.name} (region {rec.region})", "V"


def preprocess_cmd(
    path: Annotated[Path, typer.Argument(help="Recording .npz (project format, or S{n}.npz).")],
    out: Annotated[
        Path | None, typer.Option(help="Figure to write (default: <recording>_stages.png).")
    ] = None,
    channel: Annotated[str, typer.Option(help="Channel index or muscle name to plot.")] = "0",
    start: Annotated[float, typer.Option(help="Start of the plotted span [s].")] = 0.0,
    duration: Annotated[
        float | None, typer.Option(help="Length of the plotted span [s] (default: to the end).")
    ] = None,
    trial: Annotated[int | None, typer.Option(help="Trial index in a multi-trial file.")] = None,
    notch: Annotated[
        float | None, typer.Option(help="Notch fundamental [Hz]; 0 = none (default: mains_hz).")
    ] = None,
    harmonics: Annotated[int, typer.Option(help="How many notch harmonics.")] = 1,
    low: Annotated[float, typer.Option(help="Band-pass lower edge [Hz].")] = 20.0,
    high: Annotated[float, typer.Option(help="Band-pass upper edge [Hz].")] = 450.0,
    envelope_hz: Annotated[float, typer.Option(help="Envelope low-pass cut-off [Hz].")] = 5.0,
    steady: Annotated[
        bool, typer.Option(help="Start the band-pass in the first sample's steady state.")
    ] = False,
) -> None:
    """Filter a recording with the paper's chain and plot raw / band-passed / rectified /
    envelope of one channel (the paper's Fig. 17)."""
    from myoreach.settings import Settings
    from myoreach.signal import PreprocessConfig, Preprocessed, SignalError, preprocess
    from myoreach.signal.plots import plot_stages

    emg, fs, names, title, unit = _load(path, trial)
    if channel.isdigit():
        ch = int(channel)
    elif channel in names:
        ch = names.index(channel)
    else:
        _fail(f"unknown channel {channel!r}; use an index 0..{len(names) - 1} or one of {names}")
    if not 0 <= ch < emg.shape[1]:
        _fail(f"channel index must be in 0..{emg.shape[1] - 1}, got {ch}")
    first = round(start * fs)
    last = emg.shape[0] if duration is None else first + round(duration * fs)
    if start < 0 or (duration is not None and duration <= 0) or first >= emg.shape[0]:
        _fail(f"span start={start} s duration={duration} s is outside the {emg.shape[0] / fs} s")
    mains = Settings().mains_hz if notch is None else notch
    try:
        cfg = PreprocessConfig(
            fs=fs,
            band_hz=(low, high),
            notch_hz=mains if mains > 0 else None,
            notch_harmonics=harmonics,
            envelope_hz=envelope_hz,
            initial_state="steady" if steady else "rest",
        )
        result = preprocess(emg, cfg)
    except SignalError as exc:
        _fail(str(exc))
    span = slice(first, min(last, emg.shape[0]))
    shown = Preprocessed(filtered=result.filtered[span], envelope=result.envelope[span])
    target = out if out is not None else path.with_name(f"{path.stem}_stages.png")
    plot_stages(emg[span], shown, fs, ch, target, title=f"{title} - {names[ch]}", unit=unit)
    rms_raw = float(np.sqrt(np.mean(np.square(emg[span, ch], dtype=np.float64))))
    rms_f = float(np.sqrt(np.mean(np.square(shown.filtered[:, ch]))))
    out_console = _out()
    out_console.print(
        f"{names[ch]}: {shown.n_samples} samples at {fs:g} Hz; RMS raw {rms_raw:.3g} {unit}, "
        f"filtered {rms_f:.3g} {unit}, mean envelope "
        f"{float(np.mean(shown.envelope[:, ch])):.3g} {unit}"
    )
    out_console.print(f"wrote {target}", soft_wrap=True)


def filter_response_cmd(
    out: Annotated[Path, typer.Option(help="Figure to write.")] = Path("filter_response.png"),
    fs: Annotated[float, typer.Option(help="Sampling rate [Hz].")] = 2000.0,
    notch: Annotated[
        float | None, typer.Option(help="Notch fundamental [Hz]; 0 = none (default: mains_hz).")
    ] = None,
    harmonics: Annotated[int, typer.Option(help="How many notch harmonics.")] = 1,
    low: Annotated[float, typer.Option(help="Band-pass lower edge [Hz].")] = 20.0,
    high: Annotated[float, typer.Option(help="Band-pass upper edge [Hz].")] = 450.0,
) -> None:
    """Plot the band-pass + notch response (design) with gains measured on sinusoids."""
    from myoreach.settings import Settings
    from myoreach.signal import PreprocessConfig, SignalError
    from myoreach.signal.plots import plot_response

    mains = Settings().mains_hz if notch is None else notch
    try:
        cfg = PreprocessConfig(
            fs=fs, band_hz=(low, high), notch_hz=mains if mains > 0 else None,
            notch_harmonics=harmonics,
        )  # fmt: skip
        in_band = float(np.sqrt(low * high))  # geometric band centre
        probes = [5.0, 10.0, low, in_band, high, *cfg.notch_frequencies, 0.9 * cfg.nyquist]
        probes = sorted({p for p in probes if 0 < p < cfg.nyquist})
        measured = plot_response(cfg, out, tuple(probes))
    except SignalError as exc:
        _fail(str(exc))
    table = Table(title="gain measured on sinusoids through preprocess()")
    table.add_column("frequency [Hz]", justify="right")
    table.add_column("gain [dB]", justify="right")
    for f, g in measured.items():
        table.add_row(f"{f:g}", f"{g:.2f}")
    console = _out()
    console.print(table)
    console.print(f"wrote {out}", soft_wrap=True)


def bench_signal(
    seconds: Annotated[float, typer.Option(help="Signal duration per case [s].")] = 60.0,
    channels: Annotated[int, typer.Option(help="Number of channels.")] = 11,
    fs: Annotated[float, typer.Option(help="Sampling rate [Hz].")] = 2000.0,
    chunk: Annotated[
        list[int] | None, typer.Option(help="Streaming chunk size(s) [samples] (default 50, 500).")
    ] = None,
    length: Annotated[int, typer.Option(help="Window length [samples].")] = 450,
    increment: Annotated[int, typer.Option(help="Window increment [samples].")] = 50,
) -> None:
    """Throughput of streaming preprocessing, windowing and features, as multiples of real time."""
    from myoreach.signal import SignalError
    from myoreach.signal.benchmark import run_signal_benchmark
    from myoreach.signal.sos_stream import FAST_KERNEL

    sizes = tuple(chunk) if chunk else (50, 500)
    if seconds <= 0 or channels < 1 or fs <= 0 or min(sizes) < 1:
        _fail("seconds, channels, fs and chunk sizes must be positive")
    n_cases = 3 * len(sizes) + 3
    with Progress(console=_err(), transient=True) as bar:
        task = bar.add_task("signal bench", total=n_cases)

        def step(name: str) -> None:
            bar.update(task, advance=1, description=name[:50])

        try:
            results = run_signal_benchmark(
                seconds, channels, fs, sizes, length, increment, progress=step
            )
        except SignalError as exc:
            _fail(str(exc))
    table = Table(title=f"signal chain: {channels} channels at {fs:g} Hz, {seconds:g} s per case")
    for col in ("case", "x real time (wall)", "x real time (CPU)", "µs per", "vs baseline"):
        table.add_column(col, justify="left" if col == "case" else "right")
    by_name = {r.name: r for r in results}
    for r in results:
        ratio = ""
        if r.baseline is not None:
            base = by_name[r.baseline]
            ratio = f"{r.realtime_factor / base.realtime_factor:.2f}x wall"
        table.add_row(
            r.name,
            f"{r.realtime_factor:,.0f}",
            f"{r.cpu_realtime_factor:,.0f}",
            f"{r.per_call_us:,.1f} /{r.unit}",
            ratio,
        )
    console = _out()
    console.print(table)
    console.print(f"compiled sosfilt kernel in use: {FAST_KERNEL} (single process)")


def register(app: typer.Typer) -> None:
    """Add ``preprocess`` and ``filter-response`` to ``app``, ``signal`` to ``bench``."""
    app.command("preprocess")(preprocess_cmd)
    app.command("filter-response")(filter_response_cmd)
    bench_app.command("signal")(bench_signal)
