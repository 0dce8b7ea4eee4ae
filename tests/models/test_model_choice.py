"""One rule picks the station's classifier family from recorded measurements; the records
say what the runs in ``docs/results/`` say; the wizard, ``train`` and the first start use it."""

from __future__ import annotations

import inspect
import json
from pathlib import Path

import pytest

from myoreach_models.model_choice import (
    LIVE_P99_MS,
    MEASUREMENTS,
    STATION_ARCH,
    TRAIN_BUDGET_S,
    Measurement,
    ModelChoiceError,
    choose,
    sources,
    wizard_choices,
)

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results"


def _m(arch: str, acc: float, p99: float = 1.0, train: float = 1.0, **missing) -> Measurement:
    figures = {"within": acc, "level50": acc, "virtual": acc, "cross_day": acc, **missing}
    return Measurement(arch, **figures, decision_p99_ms=p99, train_s=train)


def test_the_rule_ranks_within_budget_and_breaks_ties_by_cost() -> None:
    best, cheap_tie = _m("a", 0.90, p99=3.0), _m("b", 0.898, p99=0.5)
    too_slow, too_long = (
        _m("c", 0.99, p99=LIVE_P99_MS + 0.1),
        _m("d", 0.99, train=TRAIN_BUDGET_S + 1),
    )
    unmeasured = _m("e", 0.99, cross_day=None)
    assert choose((best, too_slow, too_long, unmeasured)) == "a"
    assert choose((best, cheap_tie)) == "b"  # within TIE: the cheaper decision
    assert choose((best, _m("f", 0.85, p99=0.1))) == "a"  # cheaper but not tied
    assert unmeasured.score is None and not unmeasured.complete
    with pytest.raises(ModelChoiceError):
        choose((too_slow, unmeasured))


def test_the_station_arch_is_the_rules_choice_and_wins_on_real_data() -> None:
    assert choose(MEASUREMENTS) == STATION_ARCH
    chosen = next(m for m in MEASUREMENTS if m.arch == STATION_ARCH)
    assert chosen.within_budget and chosen.complete
    ranked = [m for m in MEASUREMENTS if m.complete and m.within_budget]
    assert len(ranked) >= 3  # a choice among several, not of one
    assert wizard_choices()[0] == STATION_ARCH
    assert set(wizard_choices()) == {m.arch for m in MEASUREMENTS}


@pytest.mark.parametrize("m", MEASUREMENTS, ids=lambda m: m.arch)
def test_each_recorded_figure_is_the_run_in_docs_results(m: Measurement) -> None:
    files = sources(m.arch)
    for figure in ("within", "level50", "virtual", "cross_day"):
        value = getattr(m, figure)
        present = [RESULTS / f for f in files[figure] if (RESULTS / f).is_file()]
        if value is None:  # not measured: then no complete run may exist either
            assert len(present) < len(files[figure]), f"{m.arch} {figure} is in docs/results"
            continue
        assert len(present) == len(files[figure]), f"{m.arch} {figure}: {files[figure]}"
        runs = [json.loads(f.read_text())["mean_accuracy"] for f in present]
        assert value == pytest.approx(sum(runs) / len(runs), abs=5e-5), (m.arch, figure)


def test_the_wizard_train_and_the_first_start_use_the_station_arch() -> None:
    from myoreach.live.virtual_model import VIRTUAL_ARCH
    from myoreach_dashboard.calibration import train_region_models
    from myoreach_models.commands.train import train_cmd

    assert VIRTUAL_ARCH == STATION_ARCH
    assert inspect.signature(train_region_models).parameters["arch"].default == STATION_ARCH
    assert inspect.signature(train_cmd).parameters["arch"].default == STATION_ARCH


def test_the_model_choice_command_prints_the_table_and_the_choice() -> None:
    import typer
    from typer.testing import CliRunner

    from myoreach_models.cli import register

    app = typer.Typer()
    register(app)
    res = CliRunner().invoke(app, ["model-choice", "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert out["station_arch"] == STATION_ARCH
    assert [f["arch"] for f in out["families"]] == [m.arch for m in MEASUREMENTS]
    res = CliRunner().invoke(app, ["model-choice"])
    assert res.exit_code == 0 and f"the station trains {STATION_ARCH}" in res.output
