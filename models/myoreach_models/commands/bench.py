"""``myoreach bench models``: single-window inference latency (batch 1, one thread) and
training time of each architecture, on random windows of the paper's shape."""

from __future__ import annotations

import time
from typing import Annotated

import typer

from myoreach_models.commands.common import fail

DEFAULT_ARCHS = "mlcnn,cnn,mlcnn-robust,lda-htd,lda-htd-log,svm-td7-log,knn-htd,rf-td7-log"


def bench_models_cmd(
    archs: Annotated[str, typer.Option(help="Comma-separated architectures.")] = DEFAULT_ARCHS,
    channels: Annotated[int, typer.Option(help="Channels.")] = 11,
    window: Annotated[int, typer.Option(help="Window length [samples].")] = 450,
    classes: Annotated[int, typer.Option(help="Classes.")] = 9,
    train_windows: Annotated[int, typer.Option(help="Training windows.")] = 1800,
    epochs: Annotated[int, typer.Option(help="Network training epochs.")] = 2,
    repeats: Annotated[int, typer.Option(help="Timed single-window predictions.")] = 500,
) -> None:
    """Print p50/p99 latency of ``predict_proba`` on one window (wall clock and CPU time of
    the thread) and the training time of each architecture."""
    import numpy as np
    import torch
    from rich.console import Console
    from rich.progress import track
    from rich.table import Table

    from myoreach_models.classifier import ClassifierError
    from myoreach_models.factory import make_classifier
    from myoreach_models.neural import TrainingOptions
    from myoreach_models.subclasses import SubclassClassifier

    if min(channels, window, classes, train_windows, epochs, repeats) < 1:
        fail("all sizes must be >= 1")
    rng = np.random.default_rng(0)
    y = rng.integers(0, classes, train_windows)
    pattern = rng.uniform(0.2, 1.0, (classes, channels))
    x = rng.standard_normal((train_windows, channels, window)) * pattern[y][:, :, None] * 1e-4
    x = x.astype(np.float32)
    regions = np.array(["L", "M", "R"])[rng.integers(0, 3, train_windows)]
    one = x[:1]
    table = Table(
        title=f"models: {channels} ch × {window} samples, {classes} classes; "
        f"latency = predict_proba of 1 window, 1 thread"
    )
    cols = (
        "architecture",
        "p50 (ms)",
        "p99 (ms)",
        "CPU p50 (ms)",
        "CPU p99 (ms)",
        "train (s)",
        "train / lda-htd",
    )
    table.add_column(cols[0], no_wrap=True)
    for col in cols[1:]:
        table.add_column(col, justify="right")
    baseline: float | None = None
    rows = []
    for arch in [a.strip() for a in archs.split(",") if a.strip()]:
        try:
            clf = make_classifier(arch, options=TrainingOptions(epochs=epochs, threads=1))
        except ClassifierError as exc:
            fail(str(exc))
        t0 = time.perf_counter()
        if isinstance(clf, SubclassClassifier):  # ``@region``: each window gets a region
            clf.fit_groups(x, y, regions)
        else:
            clf.fit(x, y)
        train_s = time.perf_counter() - t0
        torch.set_num_threads(1)
        for _ in range(20):
            clf.predict_proba(one)
        lat = np.empty(repeats)
        cpu = np.empty(repeats)
        for i in track(range(repeats), description=f"timing {arch}", transient=True):
            c, t = time.thread_time(), time.perf_counter()
            clf.predict_proba(one)
            lat[i] = time.perf_counter() - t
            cpu[i] = time.thread_time() - c
        if arch == "lda-htd":
            baseline = train_s
        q = [float(np.percentile(a, p) * 1e3) for a in (lat, cpu) for p in (50, 99)]
        rows.append((arch, q, train_s))
    for arch, q, train_s in rows:
        ratio = f"{train_s / baseline:.1f}×" if baseline else "–"
        table.add_row(arch, *(f"{v:.3f}" for v in q), f"{train_s:.2f}", ratio)
    console = Console()
    console.print(table)
    console.print(
        "wall = perf_counter (includes waiting for a core on a loaded machine); "
        "CPU = thread_time of the calling thread",
        highlight=False,
    )


def register(bench_app: typer.Typer) -> None:
    """Add ``bench models``."""
    bench_app.command("models")(bench_models_cmd)
