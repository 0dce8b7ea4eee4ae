"""Which classifier family the station trains: one rule, applied to recorded measurements.

The calibration wizard (its default), ``myoreach train`` (its default ``--arch``) and the
first start's virtual-patient model all use :data:`STATION_ARCH`, which :func:`choose` derives
from :data:`MEASUREMENTS`; ``myoreach model-choice`` prints the table and the choice.

The rule:

1. **Live budget.** One decision (``predict_proba`` of one 11 × 450 window, one thread) takes
   at most :data:`LIVE_P99_MS` of CPU time at the 99th percentile, and the family trains on
   one region's calibration (1,800 windows) in at most :data:`TRAIN_BUDGET_S` (the patient
   waits for three regions). Both from ``myoreach bench models --epochs 30``.
2. **Accuracy.** Among the families within budget, the highest mean of four window
   accuracies: real sEMG ContractionIntensity ``within`` and ``level50`` (mean of S1–S3), the
   virtual patient's external accuracy (the paper's protocol, leave one date group out, each
   region's model on MVC-normalised windows as the wizard trains it, mean of L/M/R), and real
   sEMG on another day (MultiDay, days 1–30 → 31–60, each day normalised by a 1 s
   calibration; an LDA also adapted to it, which a station could do at the start of a
   session from its MVC step: not done yet).
   A family with a figure missing is not ranked.
3. **Ties.** Scores within :data:`TIE` of the best go to the cheaper decision.

Every figure is in ``docs/results/`` (the JSON of the run that produced it, re-rendered by
``myoreach results-table --whole-cache --cache docs/results``); a test checks that the table
below says what those files say.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

#: CPU time of one decision at the 99th percentile, one thread [ms].
LIVE_P99_MS: Final[float] = 5.0
#: Training on one region's calibration (1,800 windows of 11 × 450) [s].
TRAIN_BUDGET_S: Final[float] = 20.0
#: Scores closer than this to the best count as equal (window accuracy, 0..1).
TIE: Final[float] = 0.005


@dataclass(frozen=True)
class Measurement:
    """One family's figures. Accuracies are window accuracies in [0, 1]; None: not measured.

    Attributes:
        arch: architecture name (:func:`~myoreach_models.factory.make_classifier`).
        within: ContractionIntensity ``within``, mean of S1–S3.
        level50: ContractionIntensity ``level50``, mean of S1–S3.
        virtual: the virtual patient's external accuracy, MVC-normalised, mean of L/M/R.
        cross_day: MultiDay 1–30 → 31–60 with a 1 s calibration (adapted when an LDA).
        decision_p99_ms: CPU time of one decision, 99th percentile [ms].
        train_s: training time on 1,800 windows [s].
    """

    arch: str
    within: float | None
    level50: float | None
    virtual: float | None
    cross_day: float | None
    decision_p99_ms: float | None
    train_s: float | None

    @property
    def accuracies(self) -> tuple[float | None, ...]:
        """(within, level50, virtual, cross_day)."""
        return (self.within, self.level50, self.virtual, self.cross_day)

    @property
    def complete(self) -> bool:
        """Every figure measured."""
        return None not in (*self.accuracies, self.decision_p99_ms, self.train_s)

    @property
    def within_budget(self) -> bool:
        """Measured and inside both live budgets."""
        return (
            self.decision_p99_ms is not None
            and self.train_s is not None
            and self.decision_p99_ms <= LIVE_P99_MS
            and self.train_s <= TRAIN_BUDGET_S
        )

    @property
    def score(self) -> float | None:
        """Mean of the four accuracies, None if one is missing."""
        values = [a for a in self.accuracies if a is not None]
        return sum(values) / len(values) if len(values) == len(self.accuracies) else None


def sources(arch: str) -> dict[str, tuple[str, ...]]:
    """The ``docs/results/`` files each figure of ``arch`` comes from, by figure name
    (``within``, ``level50``, ``virtual``: one per region, averaged; ``cross_day``). The
    classical families' virtual-patient runs share one protocol recording (virtual subject 1,
    this version of the virtual patient); the networks' are of the older subject-2 recording
    (``docs/classifiers.md``), with 20 epochs (patience 4) on windows every 900 samples, and
    30 epochs on real data."""
    network = any(n in arch for n in ("mlcnn", "cnn"))
    real = "e30" if network else "edefault"
    virtual = "e20p4_s1_i900_mvc_step 900" if network else "edefault_s1_mvc_subject 1"
    from myoreach_models.factory import is_lda

    day = "edefault_cal1" + ("_adapted" if is_lda(arch) else "")
    return {
        "within": (f"contraction-intensity_within_subjects_{arch}_{real}.json",),
        "level50": (f"contraction-intensity_level50_subjects_{arch}_{real}.json",),
        "virtual": tuple(f"synthetic_paper_{r}_{arch}_{virtual}.json" for r in "LMR"),
        "cross_day": (f"multiday_cross-day_1-30_31-60_{arch}_{day}.json",),
    }


class ModelChoiceError(ValueError):
    """No family is complete and within budget."""


def choose(measurements: tuple[Measurement, ...]) -> str:
    """The family the rule of this module picks (see the module docstring).

    Raises:
        ModelChoiceError: no complete measurement within budget.
    """
    ranked = [m for m in measurements if m.complete and m.within_budget]
    if not ranked:
        raise ModelChoiceError("no family is fully measured and within the live budget")
    best = max(m.score or 0.0 for m in ranked)
    tied = [m for m in ranked if (m.score or 0.0) >= best - TIE]
    return min(tied, key=lambda m: m.decision_p99_ms or 0.0).arch


#: Measured 2026-12-18 on this project's 2-core station PC: accuracies from ``docs/results/``
#: (:func:`sources`); decision p99 (CPU) and training time from ``myoreach bench models
#: --epochs 30 --repeats 300`` while three evaluations shared the two cores (the networks'
#: decision p99 is 1.5 ms on a quiet machine: README "Speed"; their training still takes
#: minutes).
MEASUREMENTS: Final[tuple[Measurement, ...]] = (
    Measurement("lda-htd", 0.8788, 0.7047, 0.9648, 0.8691, 2.177, 0.5),
    Measurement("lda-td7", 0.8944, 0.6978, 0.9818, 0.8898, 1.962, 0.68),
    Measurement("lda-htd-log", 0.9119, 0.7625, 0.9815, 0.8983, 1.948, 0.48),
    Measurement("lda-ls9-log", 0.9177, 0.7626, 0.9818, 0.9042, 3.567, 1.23),
    Measurement("lda-ls9-log-aug", 0.9232, 0.8147, 0.9832, 0.8997, 2.053, 2.32),
    Measurement("svm-td7-log", 0.9000, 0.7058, None, None, 8.841, 1.21),
    Measurement("mlcnn", 0.8870, 0.6530, 0.9687, None, 4.136, 167.4),
    Measurement("mlcnn-xsession", 0.8860, 0.7912, 0.9737, None, 3.881, 175.68),
    Measurement("lda-ls9-log-aug+mlcnn-xsession", 0.9329, 0.8302, None, None, 7.235, 179.58),
)

#: The family the station trains (the rule applied to :data:`MEASUREMENTS`).
STATION_ARCH: Final[str] = choose(MEASUREMENTS)


def wizard_choices() -> tuple[str, ...]:
    """The families the calibration wizard offers: :data:`STATION_ARCH` first, then every
    other measured one by score (unranked ones last)."""
    rest = sorted(
        (m for m in MEASUREMENTS if m.arch != STATION_ARCH),
        key=lambda m: -(m.score if m.score is not None else -1.0),
    )
    return (STATION_ARCH, *(m.arch for m in rest))
