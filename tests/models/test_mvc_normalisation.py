"""Per-session MVC normalisation: references from the protocol's MVC trials, a day's electrode
gains cancelling, clear refusals, the ``--mvc`` commands, and the host feeding such a model the
patient's latest calibration."""

from __future__ import annotations

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from myoreach.channels import CHANNEL_NAMES
from myoreach.patient.activation_grid import ActivationGrid
from myoreach.patient.arm_model import load_arm_model
from myoreach.patient.protocol import mvc_name, recording_name, synth_protocol
from myoreach.recording import load_recording, save_recording
from myoreach.signal import PreprocessConfig, SignalError, preprocess
from myoreach_models.cli import register
from myoreach_models.datasets.contraction_intensity import DatasetError
from myoreach_models.datasets.mvc_normalisation import (
    MVC_KEY,
    REFERENCE_MVC_V,
    normalise_windows,
    perturb_references,
    protocol_mvc,
)
from myoreach_models.datasets.synthetic import load_recordings, recordings_windows

SUBJECT = 2
DATES = (1, 2, 3)


@pytest.fixture(scope="module")
def protocol_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The virtual patient's protocol: 3 date groups, region M at 15 N, the 11 MVC trials of
    each date group (``mvc/``)."""
    d = tmp_path_factory.mktemp("protocol")
    grid = ActivationGrid.build(load_arm_model())
    synth_protocol(d, SUBJECT, dates=DATES, levels=[15.0], regions=["M"], grid=grid)
    return d


@pytest.fixture(scope="module")
def app() -> typer.Typer:
    a = typer.Typer()
    register(a)
    return a


def test_each_channel_reference_is_the_99th_percentile_of_its_own_muscles_trial(protocol_dir):
    refs = protocol_mvc(protocol_dir, [(SUBJECT, 2), (SUBJECT, 1), (SUBJECT, 2)], 50.0)
    assert sorted(refs) == [(SUBJECT, 1), (SUBJECT, 2)]
    for date in (1, 2):
        for i, m in enumerate(CHANNEL_NAMES):
            rec = load_recording(protocol_dir / "mvc" / mvc_name(SUBJECT, date, m))
            env = preprocess(rec.emg.astype(np.float64), PreprocessConfig(fs=rec.fs)).envelope
            assert refs[(SUBJECT, date)][i] == pytest.approx(np.percentile(env[:, i], 99), 1e-12)
    # every channel's reference is set by a real contraction: far above the noise floor
    assert (refs[(SUBJECT, 1)] > 50e-6).all()


def test_a_days_electrode_gains_cancel(protocol_dir, tmp_path):
    """Re-placed sensors scale each channel (recording and MVC trials alike): the raw windows
    change by the gains, the normalised windows do not."""
    gains = np.exp(np.random.default_rng(3).normal(0.0, 0.3, len(CHANNEL_NAMES)))
    (tmp_path / "mvc").mkdir()
    name = recording_name(SUBJECT, 1, "M", 15.0)
    files = [Path(name)] + [Path("mvc") / mvc_name(SUBJECT, 1, m) for m in CHANNEL_NAMES]
    for f in files:
        rec = load_recording(protocol_dir / f)
        save_recording(
            tmp_path / f, dataclasses.replace(rec, emg=rec.emg * gains.astype(np.float32))
        )
    base = load_recordings(protocol_dir)
    base = [r for r in base if r.date_group == 1]
    moved = load_recordings(tmp_path)
    raw_a, raw_b = recordings_windows(base), recordings_windows(moved)
    ratio = np.sqrt((raw_b.windows**2).mean(axis=(0, 2)) / (raw_a.windows**2).mean(axis=(0, 2)))
    np.testing.assert_allclose(ratio, gains, rtol=1e-4)
    a = recordings_windows(base, mvc=protocol_mvc(protocol_dir, [(SUBJECT, 1)], 50.0))
    b = recordings_windows(moved, mvc=protocol_mvc(tmp_path, [(SUBJECT, 1)], 50.0))
    scale = np.abs(a.windows).max()
    np.testing.assert_allclose(b.windows, a.windows, rtol=0, atol=1e-5 * scale)
    assert a.preprocessing[MVC_KEY] is True and MVC_KEY not in raw_a.preprocessing
    np.testing.assert_array_equal(a.labels, raw_a.labels)


def test_normalised_windows_put_every_channels_mvc_at_the_reference_scale():
    w = np.ones((2, 3, 5), np.float32) * np.array([1e-4, 2e-4, 4e-4], np.float32)[None, :, None]
    out = normalise_windows(w, [1e-4, 4e-4, 8e-4])
    np.testing.assert_allclose(out[0, :, 0], REFERENCE_MVC_V * np.array([1.0, 0.5, 0.5]))
    assert out.dtype == np.float32
    for bad in ([1e-4, 0.0, 1e-4], [1e-4, np.nan, 1e-4], [1e-4, 1e-4]):
        with pytest.raises(SignalError):
            normalise_windows(w, bad)


def test_perturbed_references_are_log_normal_and_reproducible():
    rng = np.random.default_rng(0)
    refs = {(1, d): rng.uniform(1e-4, 1e-3, 11) for d in range(1, 201)}
    out = perturb_references(refs, 0.2)
    log_ratio = np.log(np.stack([out[k] / refs[k] for k in sorted(refs)]))
    assert abs(log_ratio.mean()) < 0.02 and log_ratio.std() == pytest.approx(0.2, rel=0.05)
    backwards = dict(reversed(list(refs.items())))
    for k, v in perturb_references(backwards, 0.2).items():  # same errors, any order
        np.testing.assert_array_equal(v, out[k])
    assert all(np.array_equal(v, refs[k]) for k, v in perturb_references(refs, 0.0).items())
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(DatasetError, match="sigma"):
            perturb_references(refs, bad)


def test_missing_trials_and_references_are_named(protocol_dir, tmp_path):
    shutil.copytree(protocol_dir, tmp_path / "p")
    gone = mvc_name(SUBJECT, 3, "infraspinatus")
    (tmp_path / "p" / "mvc" / gone).unlink()
    protocol_mvc(tmp_path / "p", [(SUBJECT, 1)], 50.0)  # date 1 is complete
    with pytest.raises(DatasetError, match=gone):
        protocol_mvc(tmp_path / "p", [(SUBJECT, 1), (SUBJECT, 3)], 50.0)
    recs = load_recordings(protocol_dir)
    refs = protocol_mvc(protocol_dir, [(SUBJECT, 1)], 50.0)
    with pytest.raises(DatasetError, match="subject 2, date group 2"):
        recordings_windows(recs, mvc=refs)


def test_evaluate_mvc_runs_the_paper_protocol_and_is_refused_where_it_cannot_apply(
    app, protocol_dir, tmp_path, contraction_intensity_dir
):
    base = ["evaluate", "--dataset", "synthetic", "--protocol", "paper", "--arch", "lda-htd"]
    res = CliRunner().invoke(app, [*base, "--data", str(protocol_dir), "--mvc", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["mvc_normalised"] is True and set(out["per_group"]) == {"1", "2", "3"}
    assert out["mean_accuracy"] > 0.5  # 9 classes: chance is 0.11
    assert out["mvc_error"] == 0.0
    args = [*base, "--data", str(protocol_dir), "--json", "--mvc-error", "0.3"]
    res = CliRunner().invoke(app, [*args, "--mvc"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["mvc_error"] == 0.3
    res = CliRunner().invoke(app, args)
    assert res.exit_code != 0 and "--mvc-error needs --mvc" in res.output
    # recordings without their MVC trials: a clear error, no traceback
    for f in protocol_dir.glob("*.npz"):
        shutil.copy(f, tmp_path / f.name)
    res = CliRunner().invoke(app, [*base, "--data", str(tmp_path), "--mvc"])
    assert res.exit_code != 0 and "MVC normalisation needs the 11 MVC trials" in res.output
    assert "Traceback" not in res.output
    res = CliRunner().invoke(
        app,
        ["evaluate", "--dataset", "contraction-intensity", "--data",
         str(contraction_intensity_dir), "--protocol", "within", "--arch", "lda-htd", "--mvc"],
    )  # fmt: skip
    assert res.exit_code != 0 and "--mvc is for the synthetic protocol" in res.output


def test_train_mvc_model_is_fed_the_patients_latest_calibration_on_the_host(
    app, protocol_dir, tmp_path, monkeypatch
):
    from myoreach.live.host_pipeline import HostConfig
    from myoreach.live.patient_models import MvcScaledModel, PatientPipelines, stream_of
    from myoreach.storage import (
        Calibration,
        Patient,
        make_engine,
        make_session_factory,
        upgrade_database,
    )
    from myoreach_models.registry import ModelRegistry, RegistryError
    from myoreach_models.stream_spec import StreamMismatchError

    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("MYOREACH_DATABASE_URL", raising=False)
    url = f"sqlite:///{tmp_path / 'myoreach.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    with make_session_factory(engine).begin() as db:
        db.add(Patient(code="P-MVC"))
    args = ["train", "--data", str(protocol_dir), "--arch", "lda-htd", "--patient", "1"]
    res = CliRunner().invoke(app, [*args, "--mvc", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["mvc_normalised"] is True and out["validation_accuracy"] > 0.5
    registry = ModelRegistry(engine, tmp_path / "models")
    assert registry.spec(out["id"]).preprocessing[MVC_KEY] is True
    with pytest.raises(StreamMismatchError, match="preprocessing"):  # a raw stream is refused
        registry.load(out["id"], **stream_of(HostConfig()))

    pipelines = PatientPipelines(engine, tmp_path / "models", HostConfig())
    with pytest.raises(RegistryError, match="has no MVC calibration"):
        pipelines.prepare(1)
    mvc = protocol_mvc(protocol_dir, [(SUBJECT, 2)], 50.0)[(SUBJECT, 2)]
    with make_session_factory(engine).begin() as db:
        db.add(Calibration(patient_id=1, mvc=[0.1] * 4, channel_names=["a", "b", "c", "d"], fs=2e3))
        db.add(
            Calibration(patient_id=1, mvc=mvc.tolist(), channel_names=list(CHANNEL_NAMES), fs=2e3)
        )
        db.add(Calibration(patient_id=1, mvc=[0.1] * 3, channel_names=["a", "b", "c"], fs=2e3))
    prepared = pipelines.prepare(1)  # the latest calibration with the stream's channels
    model = prepared.models.models["M"]
    assert isinstance(model, MvcScaledModel) and prepared.models.calibration_id == 2
    np.testing.assert_array_equal(model.mvc, mvc)
    rec = load_recording(protocol_dir / recording_name(SUBJECT, 2, "M", 15.0))
    w = recordings_windows([rec]).windows[:40]
    expected = model.inner.predict_proba(w * (REFERENCE_MVC_V / mvc)[None, :, None])
    np.testing.assert_allclose(model.predict_proba(w), expected, rtol=1e-6)
    # the MVC-normalised model recognises the held movements of a day it was trained on
    y = recordings_windows([rec]).labels
    acc = np.mean(
        model.inner.classes_[model.predict_proba(recordings_windows([rec]).windows).argmax(1)] == y
    )
    assert acc > 0.6
    # a new calibration reloads the models (cache key), an unchanged one reuses them
    assert pipelines.prepare(1).reused
    with make_session_factory(engine).begin() as db:
        db.add(
            Calibration(
                patient_id=1, mvc=(mvc * 2).tolist(), channel_names=list(CHANNEL_NAMES), fs=2e3
            )
        )
    again = pipelines.prepare(1)
    assert not again.reused and again.models.calibration_id == 4
    engine.dispose()


def test_train_mvc_trials_reads_a_calibration_folder_as_the_wizard_stores_it(
    app, protocol_dir, tmp_path, monkeypatch
):
    """``--mvc-trials DIR`` (``mvc_<muscle>.npz``) gives the model ``--mvc`` trains from the
    protocol's own trials of that day; a skipped muscle's channel is estimated."""
    from myoreach_models.datasets.mvc_normalisation import folder_mvc
    from myoreach_models.factory import load_classifier

    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path / "state"))
    monkeypatch.delenv("MYOREACH_DATABASE_URL", raising=False)
    rec_name = recording_name(SUBJECT, 2, "M", 15.0)
    day = tmp_path / "protocol_day2"  # the protocol's layout, one day
    (day / "mvc").mkdir(parents=True)
    shutil.copy(protocol_dir / rec_name, day)
    patient = tmp_path / "patient_1"  # the wizard's layout
    trials = patient / "mvc_20261213T101500000000"
    trials.mkdir(parents=True)
    shutil.copy(protocol_dir / rec_name, patient / "protocol_M_15N_20261213T102000000000.npz")
    for m in CHANNEL_NAMES:
        shutil.copy(protocol_dir / "mvc" / mvc_name(SUBJECT, 2, m), day / "mvc")
        shutil.copy(protocol_dir / "mvc" / mvc_name(SUBJECT, 2, m), trials / f"mvc_{m}.npz")
    base = ["train", "--arch", "lda-htd", "--json"]
    by_protocol = CliRunner().invoke(app, [*base, "--data", str(day), "--mvc"])
    by_folder = CliRunner().invoke(
        app, [*base, "--data", str(patient), "--mvc-trials", str(trials)]
    )
    assert by_protocol.exit_code == 0 and by_folder.exit_code == 0, by_folder.output
    a, b = json.loads(by_protocol.stdout), json.loads(by_folder.stdout)
    assert b["mvc_normalised"] is True
    clf_a, clf_b = (
        load_classifier(Path(a["artifact_path"])),
        load_classifier(Path(b["artifact_path"])),
    )
    assert clf_b.spec is not None and clf_b.spec.preprocessing[MVC_KEY] is True
    w = recordings_windows([load_recording(day / rec_name)]).windows[:50]
    np.testing.assert_array_equal(clf_b.predict_proba(w), clf_a.predict_proba(w))
    # a skipped muscle: its channel takes the largest reference over the other trials
    (trials / "mvc_biceps_brachii.npz").unlink()
    ref = folder_mvc(trials, 50.0)
    full = protocol_mvc(protocol_dir, [(SUBJECT, 2)], 50.0)[(SUBJECT, 2)]
    k = CHANNEL_NAMES.index("biceps_brachii")
    estimate = max(  # the channel's 99th percentile in each other muscle's trial
        np.percentile(
            preprocess(
                load_recording(trials / f"mvc_{m}.npz").emg.astype(np.float64),
                PreprocessConfig(notch_hz=50.0),
            ).envelope[:, k],
            99,
        )
        for m in CHANNEL_NAMES
        if m != "biceps_brachii"
    )
    np.testing.assert_array_equal(np.delete(ref, k), np.delete(full, k))
    assert ref[k] == pytest.approx(estimate, rel=1e-12) and ref[k] < full[k]
    # refusals: both sources, an empty folder
    both = CliRunner().invoke(
        app, [*base, "--data", str(day), "--mvc", "--mvc-trials", str(trials)]
    )
    assert both.exit_code == 2 and "not both" in both.output
    empty = tmp_path / "empty"
    empty.mkdir()
    res = CliRunner().invoke(app, [*base, "--data", str(patient), "--mvc-trials", str(empty)])
    assert res.exit_code == 2 and "no MVC trial" in res.output


def test_tune_mvc_tunes_on_normalised_windows(
    app, protocol_dir, tmp_path, monkeypatch, contraction_intensity_dir
):
    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("MYOREACH_DATABASE_URL", raising=False)
    plots = str(tmp_path / "plots")
    args = ["tune", "--arch", "cnn", "--trials", "1", "--epochs", "1", "--threads", "1",
            "--subsample", "8", "--plot-dir", plots, "--json", "--mvc"]  # fmt: skip
    res = CliRunner().invoke(app, [*args, "--dataset", "synthetic", "--data", str(protocol_dir)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["study"].endswith("-mvc") and out["n_trials"] == 1
    res = CliRunner().invoke(
        app,
        [*args, "--dataset", "contraction-intensity", "--data", str(contraction_intensity_dir),
         "--protocol", "within"],
    )  # fmt: skip
    assert res.exit_code != 0 and "--mvc is for the synthetic protocol" in res.output


def test_results_table_mvc_rows_and_cache_entries(
    app, protocol_dir, tmp_path, contraction_intensity_dir
):
    cache, doc = tmp_path / "cache", tmp_path / "doc.md"
    args = ["results-table", "--synthetic-data", str(protocol_dir), "--regions", "M",
            "--archs", "lda-htd", "--cache", str(cache), "--out", str(doc), "--mvc"]  # fmt: skip
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(app, [*args, "--label", "again"])
    assert res.exit_code == 0, res.output
    names = sorted(p.name for p in cache.glob("*.json"))
    assert names == [
        "synthetic_paper_M_lda-htd_edefault_s1_mvc.json",
        "synthetic_paper_M_lda-htd_edefault_s1_mvc_again.json",
    ]
    entry = json.loads((cache / names[0]).read_text())
    assert entry["mvc_normalised"] is True and entry["arch"] == "lda-htd (MVC)"
    assert "| lda-htd (MVC, again) |" in doc.read_text()
    real = ["--real-data", str(contraction_intensity_dir)]
    res = CliRunner().invoke(app, [*args, *real])
    assert res.exit_code != 0 and "--mvc is for the synthetic protocol" in res.output
