"""What each session metric means, in words a clinician reads, and the paper's values to
compare with.

:data:`GUIDES` gives, for every stored metric, a plain-language name, the paper's symbol, a
one-line explanation, its unit and which way is better. :data:`PAPER_SESSION_RESULTS` holds
the paper's session results with its real subject (Figs. 30–42, λs / λd / λl per mode and
path), the reference a report prints next to a patient's values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Final, Literal

#: Which way a metric is better: larger, smaller, or nearer to 1.
Better = Literal["higher", "lower", "near 1"]

_BETTER_TEXT: Final[dict[Better, str]] = {
    "higher": "higher is better",
    "lower": "lower is better",
    "near 1": "closest to 1 is best",
}


@dataclass(frozen=True)
class MetricGuide:
    """One metric explained.

    Attributes:
        key: the stored name (``trial_metrics`` column).
        name: plain-language name.
        symbol: the paper's symbol (``λs``), or ``""``.
        explanation: one line: what it measures.
        unit: unit of the value (``""``: dimensionless).
        better: which way is better.
        decimals: decimals shown.
    """

    key: str
    name: str
    symbol: str
    explanation: str
    unit: str
    better: Better
    decimals: int = 2

    @property
    def better_text(self) -> str:
        """``higher is better``, ``lower is better`` or ``closest to 1 is best``."""
        return _BETTER_TEXT[self.better]

    @property
    def label(self) -> str:
        """Name with symbol and unit, e.g. ``Smoothness (λs)`` or ``Movement time [s]``."""
        symbol = f" ({self.symbol})" if self.symbol else ""
        unit = f" [{self.unit}]" if self.unit else ""
        return f"{self.name}{symbol}{unit}"

    def format(self, value: float | None) -> str:
        """The value with the guide's decimals; ``–`` when missing or not finite."""
        if value is None or not math.isfinite(value):
            return "–"
        return f"{value:.{self.decimals}f}"


#: Every stored session metric, in the order reports show them.
GUIDES: Final[dict[str, MetricGuide]] = {
    g.key: g
    for g in (
        MetricGuide(
            "smoothness",
            "Smoothness",
            "λs",
            "mean over top speed of the hand; 1 is a perfectly even movement",
            "",
            "higher",
        ),
        MetricGuide(
            "range_deviation",
            "Staying on the path",
            "λd",
            "1 when the hand stays on the path; falls as it strays from it",
            "",
            "higher",
            decimals=3,
        ),
        MetricGuide(
            "normalized_path_length",
            "Path length ratio",
            "λl",
            "distance the hand travelled over the path's length; 1 is no detour",
            "",
            "near 1",
        ),
        MetricGuide(
            "sparc",
            "Movement smoothness (SPARC)",
            "",
            "spectral arc length of the speed; nearer 0 is smoother (typically -1.5 to -6)",
            "",
            "higher",
        ),
        MetricGuide(
            "n_speed_peaks",
            "Speed peaks",
            "",
            "how often the hand sped up and slowed down; fewer is a more fluent movement",
            "",
            "lower",
            decimals=0,
        ),
        MetricGuide(
            "movement_time",
            "Movement time",
            "",
            "time the hand was moving",
            "s",
            "lower",
            decimals=1,
        ),
        MetricGuide(
            "mean_speed",
            "Mean speed",
            "",
            "average speed of the hand",
            "m/s",
            "higher",
            decimals=3,
        ),
        MetricGuide(
            "classifier_accuracy",
            "Intent recognition",
            "",
            "share of the patient's intents the classifier recognised",
            "",
            "higher",
        ),
    )
}

#: The paper's λs, λd, λl with its subject, by (mode, path) (Figs. 30–42).
PAPER_SESSION_RESULTS: Final[dict[tuple[str, str], tuple[float, float, float]]] = {
    ("open-loop", "circle"): (0.5388, 0.8885, 1.37),
    ("open-loop", "sine2"): (0.48, 0.32, 1.27),
    ("closed-loop", "circle"): (0.5381, 0.8711, 1.10),
    ("closed-loop", "co-ptp"): (0.48, 0.03, 1.41),
    ("closed-loop", "sine1"): (0.54, 0.19, 0.99),
}
#: The metrics of :data:`PAPER_SESSION_RESULTS`, in its order.
PAPER_METRICS: Final[tuple[str, str, str]] = (
    "smoothness",
    "range_deviation",
    "normalized_path_length",
)


def paper_reference(mode: str, path: str, metric: str) -> float | None:
    """The paper's value of ``metric`` for ``mode`` and ``path``, or None when it has none."""
    values = PAPER_SESSION_RESULTS.get((mode, path))
    if values is None or metric not in PAPER_METRICS:
        return None
    return values[PAPER_METRICS.index(metric)]


#: Session modes in words (the stored name in brackets in reports).
MODE_NAMES: Final[dict[str, str]] = {
    "open-loop": "Robot moves, the patient steers by muscle effort (open loop, isometric)",
    "closed-loop": "The patient moves with the robot (closed loop)",
}
#: Paths in words.
PATH_TITLES: Final[dict[str, str]] = {
    "circle": "Circle",
    "co-ptp": "Centre out to points and back",
    "sine1": "Wave, two periods",
    "sine2": "Wave, one period",
}
