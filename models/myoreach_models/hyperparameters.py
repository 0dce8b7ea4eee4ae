"""The tunable hyperparameters of the paper's networks (Table 1): defaults and Optuna ranges."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Final


class HyperparameterError(ValueError):
    """A hyperparameter is unknown or outside its range."""


@dataclass(frozen=True)
class Hyperparameters:
    """Table 1 of the paper, with its defaults ("OMV" column).

    Attributes:
        learning_rate: Adam step size.
        num_filters_1: Filters of the first convolutional layer (of each stream for the MLCNN).
        num_filters_2: Filters of the second convolutional layer.
        dropout_rate: Dropout before the output layer, in [0, 1).
        dense_units: Neurons of the fully connected layer.
        batch_size: Windows per training step.
        l2_reg: L2 penalty coefficient on the weights (``None`` = no penalty, the default).
    """

    learning_rate: float = 1e-3
    num_filters_1: int = 32
    num_filters_2: int = 64
    dropout_rate: float = 0.5
    dense_units: int = 128
    batch_size: int = 64
    l2_reg: float | None = None

    def __post_init__(self) -> None:
        if not self.learning_rate > 0:
            raise HyperparameterError(f"learning_rate must be > 0, got {self.learning_rate}")
        for name in ("num_filters_1", "num_filters_2", "dense_units", "batch_size"):
            if int(getattr(self, name)) < 1:
                raise HyperparameterError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not 0.0 <= self.dropout_rate < 1.0:
            raise HyperparameterError(f"dropout_rate must be in [0, 1), got {self.dropout_rate}")
        if self.l2_reg is not None and self.l2_reg < 0:
            raise HyperparameterError(f"l2_reg must be >= 0 or None, got {self.l2_reg}")

    def to_dict(self) -> dict[str, Any]:
        """Plain-JSON form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Hyperparameters:
        """Inverse of :meth:`to_dict`; unknown keys raise :class:`HyperparameterError`."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise HyperparameterError(f"unknown hyperparameter(s): {', '.join(unknown)}")
        return cls(**data)


#: Optuna search ranges of Table 1: name -> (low, high, log scale).
SEARCH_SPACE: Final[dict[str, tuple[float, float, bool]]] = {
    "learning_rate": (1e-5, 1e-2, True),
    "num_filters_1": (10, 128, False),
    "num_filters_2": (20, 256, False),
    "dropout_rate": (0.1, 0.5, False),
    "dense_units": (64, 512, False),
    "batch_size": (32, 128, False),
    "l2_reg": (1e-7, 1e-3, True),
}
