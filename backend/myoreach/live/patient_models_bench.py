"""Benchmark of the host's per-session model switch (``myoreach bench host-switch``).

A throw-away SQLite registry holds one all-region model per patient; sessions alternate
between the patients and each asks :meth:`PatientPipelines.prepare` for its pipeline. The
first session of a model set reads the artifact, checks it against the stream and warms it
up (one window); later sessions of an unchanged set reuse the loaded models and pay one
registry query plus a fresh pipeline. Both are timed in the same process and quoted as a
ratio. The models are fitted on random windows (timing only, not accuracy).
"""

from __future__ import annotations

import functools
import statistics
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn

from myoreach.channels import CHANNEL_NAMES, EMG_FS, N_CHANNELS
from myoreach_models.model_choice import STATION_ARCH

if TYPE_CHECKING:  # imported where used: the CLI registers this module at start-up
    from myoreach.live.host_pipeline import HostConfig
    from myoreach_models.classifier import IntentClassifier

#: Architectures timed by default (the virtual patient's classical model, a network).
DEFAULT_ARCHS = f"{STATION_ARCH},mlcnn"


@dataclass(frozen=True)
class SwitchResult:
    """Times of one architecture [s]: first session of each patient, later sessions."""

    arch: str
    new_set_s: list[float]
    reused_s: list[float]

    @property
    def ratio(self) -> float:
        """Median new-set time / median reused time."""
        return statistics.median(self.new_set_s) / statistics.median(self.reused_s)


def _fitted(arch: str, seed: int, config: HostConfig) -> IntentClassifier:
    from myoreach.live.patient_models import stream_of
    from myoreach_models.factory import make_classifier
    from myoreach_models.neural import TrainingOptions
    from myoreach_models.stream_spec import StreamSpec

    rng = np.random.default_rng(seed)
    y = np.arange(90) % 9
    w = rng.normal(0.0, 1e-4, (90, N_CHANNELS, config.window)).astype(np.float32)
    w *= 1.0 + y[:, None, None].astype(np.float32)  # classes differ in amplitude
    clf = make_classifier(arch, options=TrainingOptions(epochs=1, patience=0), seed=seed)
    clf.fit(w, y.astype(np.int64))
    assert clf.classes_ is not None
    clf.spec = StreamSpec(
        channel_names=CHANNEL_NAMES,
        fs=EMG_FS,
        window=config.window,
        increment=config.increment,
        classes=tuple(int(c) for c in clf.classes_),
        preprocessing=stream_of(config)["preprocessing"],
    )
    return clf


def run_switch(
    arch: str,
    patients: int,
    rounds: int,
    on_session: Callable[[], None] | None = None,
) -> SwitchResult:
    """Register ``patients`` models of ``arch``, then run ``rounds`` rounds of one session
    per patient; round 1 loads every set, later rounds reuse them."""
    from myoreach.live.host_pipeline import HostConfig
    from myoreach.live.patient_models import PatientPipelines
    from myoreach.storage import Patient, make_engine, make_session_factory, upgrade_database
    from myoreach_models.registry import ModelRegistry

    config = HostConfig()
    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        upgrade_database(url)
        engine = make_engine(url)
        try:
            with make_session_factory(engine).begin() as db:
                rows = [Patient(code=f"BENCH-{i}") for i in range(patients)]
                db.add_all(rows)
                db.flush()
                ids = [int(r.id) for r in rows]
            registry = ModelRegistry(engine, Path(tmp) / "models")
            for i, pid in enumerate(ids):
                registry.register(_fitted(arch, i, config), patient_id=pid)
            pipelines = PatientPipelines(engine, registry.artifact_dir, config, cache_size=patients)
            new_set: list[float] = []
            reused: list[float] = []
            for r in range(rounds):
                for pid in ids:
                    t0 = time.perf_counter()
                    prepared = pipelines.prepare(pid)
                    (reused if prepared.reused else new_set).append(time.perf_counter() - t0)
                    if on_session is not None:
                        on_session()
                if r == 0:
                    new_set = new_set[1:] or new_set  # the very first pays the lazy imports
        finally:
            engine.dispose()
    return SwitchResult(arch, new_set, reused)


def bench_host_switch_cmd(
    archs: Annotated[str, typer.Option(help="Comma-separated architectures.")] = DEFAULT_ARCHS,
    patients: Annotated[int, typer.Option(min=2, max=20, help="Patients (model sets).")] = 4,
    rounds: Annotated[int, typer.Option(min=2, max=50, help="Sessions per patient.")] = 6,
) -> None:
    """Host: a session's model switch, new model set (load + check + warm-up) vs reused."""
    from myoreach_models.classifier import ClassifierError

    names = [a.strip() for a in archs.split(",") if a.strip()]
    results: list[SwitchResult] = []
    err = Console(stderr=True)
    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                  console=err) as prog:  # fmt: skip
        for arch in names:
            task = prog.add_task(arch, total=patients * rounds)
            try:
                advance: Callable[[], None] = functools.partial(prog.advance, task)
                results.append(run_switch(arch, patients, rounds, advance))
            except ClassifierError as exc:
                err.print(f"[red]{arch}: {exc}[/red]")
                raise typer.Exit(2) from exc
    typer.echo(f"session_start -> pipeline ready, {patients} patients x {rounds} sessions [ms]:")
    for r in results:
        typer.echo(
            f"  {r.arch:14s} new model set median {1e3 * statistics.median(r.new_set_s):7.1f}"
            f"   reused median {1e3 * statistics.median(r.reused_s):6.1f}"
            f"   (p90 {1e3 * float(np.percentile(r.reused_s, 90)):6.1f})   ratio {r.ratio:5.1f}x"
        )
