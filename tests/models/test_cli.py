"""The commands on tiny recordings: JSON contract, registration, tuning, clean failures."""

from __future__ import annotations

import json

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from myoreach_models.cli import register

from .synthetic_data import write_protocol_recordings


@pytest.fixture(scope="module")
def app():
    a = typer.Typer()
    register(a)
    return a


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    d = tmp_path_factory.mktemp("recs")
    write_protocol_recordings(d, n_groups=3, phase_s=3.0)  # 3 s: windows left after 1 s settle
    return d


def test_evaluate_json_contract(app, recordings, tmp_path):
    res = CliRunner().invoke(
        app,
        [
            "evaluate",
            "--dataset",
            "synthetic",
            "--data",
            str(recordings),
            "--protocol",
            "paper",
            "--arch",
            "lda-htd",
            "--json",
            "--plot-dir",
            str(tmp_path),
        ],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert set(out["per_group"]) == {"1", "2", "3"}
    assert 0.8 < out["mean_accuracy"] <= 1.0
    assert (tmp_path / "confusion_synthetic_paper_lda-htd.png").stat().st_size > 1000


def test_evaluate_takes_tuned_hyperparameters(app, recordings, tmp_path):
    best = tmp_path / "tune.json"
    best.write_text(json.dumps({"best_params": {"num_filters_1": 5, "dense_units": 16}}))
    args = ["evaluate", "--dataset", "synthetic", "--data", str(recordings), "--protocol"]
    args += ["paper", "--arch", "cnn", "--epochs", "1", "--threads", "1", "--json"]
    res = CliRunner().invoke(app, [*args, "--hp", str(best)])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert set(out["per_group_epochs"].values()) == {1}  # --epochs 1
    hp = out["hyperparameters"]
    assert hp["num_filters_1"] == 5 and hp["dense_units"] == 16 and hp["num_filters_2"] == 64
    for bad in ('{"bogus": 1}', '{"dropout_rate": 2}', "[1, 2]", str(tmp_path / "none.json")):
        res = CliRunner().invoke(app, [*args, "--hp", bad])
        assert res.exit_code == 2, (bad, res.output)
        assert "error:" in res.output and "Traceback" not in res.output


def test_seed_varies_the_training_only_and_is_recorded(app, recordings, tmp_path):
    args = ["evaluate", "--dataset", "synthetic", "--data", str(recordings), "--protocol"]
    args += ["paper", "--arch", "cnn", "--epochs", "2", "--threads", "1", "--json"]
    runs = {}
    for extra in ([], ["--seed", "0"], ["--seed", "1"]):
        res = CliRunner().invoke(app, [*args, *extra])
        assert res.exit_code == 0, res.output
        runs[" ".join(extra)] = json.loads(res.stdout)
    default, zero, one = runs[""], runs["--seed 0"], runs["--seed 1"]
    assert default["seed"] == 0 and one["seed"] == 1
    assert zero["confusion_matrix"] == default["confusion_matrix"]  # 0 is the default
    assert one["confusion_matrix"] != default["confusion_matrix"]  # other weights, shuffling
    # the same test windows either way: the splits do not depend on the seed
    assert sum(map(sum, one["confusion_matrix"])) == sum(map(sum, default["confusion_matrix"]))
    table = ["results-table", "--synthetic-data", str(recordings), "--archs", "cnn"]
    res = CliRunner().invoke(app, [*table, "--seed", "1", "--cache", str(tmp_path)])
    assert res.exit_code == 2 and "needs a --label" in res.output


def test_evaluate_bad_input_exits_cleanly(app, recordings, tmp_path):
    runner = CliRunner()
    cases = [
        ["--dataset", "synthetic", "--data", str(tmp_path / "nope"), "--protocol", "paper"],
        ["--dataset", "synthetic", "--data", str(recordings), "--protocol", "within"],
        [
            "--dataset",
            "synthetic",
            "--data",
            str(recordings),
            "--protocol",
            "paper",
            "--arch",
            "transformer",
        ],
        [
            "--dataset",
            "contraction-intensity",
            "--data",
            str(recordings),
            "--protocol",
            "within",
            "--subjects",
            "x",
        ],
    ]
    for args in cases:
        res = runner.invoke(app, ["evaluate", *args])
        assert res.exit_code == 2, (args, res.output)
        assert "error:" in res.output and "Traceback" not in res.output


def test_train_registers_a_model(app, recordings, tmp_path, monkeypatch):
    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("MYOREACH_DATABASE_URL", raising=False)
    res = CliRunner().invoke(
        app, ["train", "--data", str(recordings), "--arch", "lda-htd", "--region", "L", "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["id"] == 1 and out["validation_accuracy"] > 0.8
    from myoreach.storage import make_engine
    from myoreach_models.registry import ModelRegistry

    engine = make_engine(f"sqlite:///{tmp_path / 'myoreach.db'}")
    loaded = ModelRegistry(engine, tmp_path / "models").load_active(
        None, "L", fs=1000.0, increment=50
    )
    engine.dispose()
    assert loaded.region == "L" and loaded.spec.window == 450


def test_train_registers_a_sub_class_model_for_all_regions(app, recordings, tmp_path, monkeypatch):
    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path))
    monkeypatch.delenv("MYOREACH_DATABASE_URL", raising=False)
    args = ["train", "--data", str(recordings), "--arch", "lda-htd@region", "--json"]
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["validation_accuracy"] > 0.8
    from myoreach.storage import make_engine
    from myoreach_models.registry import ModelRegistry
    from myoreach_models.subclasses import SubclassClassifier

    engine = make_engine(f"sqlite:///{tmp_path / 'myoreach.db'}")
    loaded = ModelRegistry(engine, tmp_path / "models").load_active(
        None, None, fs=1000.0, increment=50
    )
    engine.dispose()
    clf = loaded.classifier
    assert isinstance(clf, SubclassClassifier) and clf.architecture == "lda-htd@region"
    # two regions (L, M) in the recordings: rest + 3 directions × 2 regions
    assert clf.class_of is not None and len(clf.class_of) == 7
    assert clf.classes_ is not None and clf.classes_.tolist() == [0, 1, 2, 3]


def test_tune_runs_trials_on_the_database(app, recordings, tmp_path, monkeypatch):
    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path))
    res = CliRunner().invoke(
        app,
        [
            "tune",
            "--dataset",
            "synthetic",
            "--data",
            str(recordings),
            "--arch",
            "cnn",
            "--trials",
            "2",
            "--epochs",
            "1",
            "--threads",
            "1",
            "--increment",
            "225",
            "--subsample",
            "2",
            "--plot-dir",
            str(tmp_path / "plots"),
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["n_trials"] == 2 and out["storage"].startswith("sqlite:///")
    assert set(out["best_params"]) == {
        "learning_rate",
        "num_filters_1",
        "num_filters_2",
        "dropout_rate",
        "dense_units",
        "batch_size",
        "l2_reg",
    }
    assert (tmp_path / "plots" / f"{out['study']}_history.png").exists()
    from myoreach_models.datasets.synthetic import load_recordings, recordings_windows
    from myoreach_models.evaluation import split_validation

    full = recordings_windows(load_recordings(recordings), increment=225, settle=1.0)
    fit, val = split_validation(full, 0.2, 0, "recording")
    # --subsample 2 keeps every second window of each part
    assert out["n_train_windows"] == (len(fit) + 1) // 2
    assert out["n_validation_windows"] == (len(val) + 1) // 2
    assert sum(out["states"].values()) == 2
    assert out["defaults_trial"] is None  # not asked for


def test_tune_include_defaults_runs_table1_first_and_once(app, recordings, tmp_path, monkeypatch):
    import optuna

    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path))
    storage = f"sqlite:///{tmp_path / 'tune.db'}"
    args = ["tune", "--dataset", "synthetic", "--data", str(recordings), "--arch", "cnn"]
    opts = ["--trials", "2", "--epochs", "1", "--threads", "1", "--increment", "225"]
    more = ["--include-defaults", "--storage", storage, "--plot-dir", str(tmp_path), "--json"]
    first = CliRunner().invoke(app, [*args, *opts, *more])
    assert first.exit_code == 0, first.output
    out = json.loads(first.stdout)
    assert out["defaults_trial"] == 0 and out["defaults_state"] == "COMPLETE"
    study = optuna.load_study(study_name=out["study"], storage=storage)
    assert study.trials[0].params == {
        "learning_rate": 1e-3,
        "num_filters_1": 32,
        "num_filters_2": 64,
        "dropout_rate": 0.5,
        "dense_units": 128,
        "batch_size": 64,
        "l2_reg": 1e-7,  # Table 1: none; the lowest penalty of the range
    }
    assert out["defaults_value"] == study.trials[0].value
    assert study.trials[1].params != study.trials[0].params  # then TPE draws
    again = CliRunner().invoke(app, [*args, *opts, *more])  # resuming: not a second time
    assert again.exit_code == 0, again.output
    study = optuna.load_study(study_name=out["study"], storage=storage)
    assert len(study.trials) == 4
    assert sum(bool(t.user_attrs.get("table1_defaults")) for t in study.trials) == 1


def test_bench_models_times_plain_and_sub_class_models():
    from myoreach_models.commands.bench import register as register_bench

    bench, root = typer.Typer(), typer.Typer()
    register_bench(bench)
    root.add_typer(bench, name="bench")
    args = ["bench", "models", "--archs", "lda-htd,lda-htd@region", "--train-windows", "60"]
    size = ["--repeats", "5", "--channels", "3", "--window", "64"]
    res = CliRunner().invoke(root, [*args, *size], env={"COLUMNS": "200"})  # the whole table
    assert res.exit_code == 0, res.output
    assert "lda-htd@region" in res.stdout and "1.0×" in res.stdout  # lda-htd is the baseline
    bad = CliRunner().invoke(root, ["bench", "models", "--archs", "nonsense", "--repeats", "1"])
    assert bad.exit_code == 2 and "unknown architecture" in bad.output


def test_tune_refuses_a_non_network_and_names_the_networks(app, recordings):
    base = ["tune", "--dataset", "synthetic", "--data", str(recordings), "--arch"]
    for arch in ("lda-htd@region", "lda-htd", "mlcnn@", "mlcnn+lda-htd"):
        res = CliRunner().invoke(app, [*base, arch])
        assert res.exit_code == 2 and "Traceback" not in res.output, arch
        assert "must be a network" in res.output and "mlcnn-xsession" in res.output


def test_tune_a_sub_class_network_scores_the_classes(app, recordings, tmp_path, monkeypatch):
    """``tune --arch mlcnn@region``: each trial's value is the accuracy of the *classes* on the
    validation recordings, recomputed here from a model retrained with the trial's values."""
    import optuna

    from myoreach_models.datasets.synthetic import load_recordings, recordings_windows
    from myoreach_models.evaluation import fit_validated, split_validation
    from myoreach_models.factory import make_classifier
    from myoreach_models.hyperparameters import Hyperparameters
    from myoreach_models.neural import TrainingOptions

    monkeypatch.setenv("MYOREACH_DATA_DIR", str(tmp_path))
    storage = f"sqlite:///{tmp_path / 'tune.db'}"
    args = ["tune", "--dataset", "synthetic", "--data", str(recordings), "--arch", "mlcnn@region"]
    opts = ["--trials", "2", "--epochs", "2", "--threads", "1", "--increment", "225"]
    res = CliRunner().invoke(
        app, [*args, *opts, "--storage", storage, "--plot-dir", str(tmp_path), "--json"]
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["study"] == "mlcnn@region-synthetic-paper-all"
    study = optuna.load_study(study_name=out["study"], storage=storage)
    trial = study.trials[0]
    full = recordings_windows(load_recordings(recordings), increment=225, settle=1.0)
    fit, val = split_validation(full, 0.2, 0, "recording")
    options = TrainingOptions(epochs=2, patience=0, threads=1, seed=trial.number)
    clf = make_classifier("mlcnn@region", Hyperparameters(**trial.params), options)
    fit_validated(clf, fit, val)
    # two regions: rest + 3 directions x 2 regions sub-classes inside, 4 classes outside
    assert clf.class_of is not None and len(clf.class_of) == 7
    assert trial.value == pytest.approx(np.mean(clf.predict(val.windows) == val.labels))
