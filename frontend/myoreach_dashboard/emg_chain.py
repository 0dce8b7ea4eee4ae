"""The chain of "be the patient": EMG → the live host's pipeline → post-processed intent.

:class:`EmgChain` runs :class:`myoreach.live.host_pipeline.IntentPipeline` (streaming
preprocessing, 450-sample windows every 50 samples, the model of the cursor's region,
confidence rejection and majority vote) in-process, on the dashboard's EMG. Regions without a
trained model use the nearest trained region's model (the wizard may have recorded only
some regions).
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from myoreach.channels import N_CLASSES
from myoreach.live.host_pipeline import Decision, HostConfig, IntentModel, IntentPipeline
from myoreach.signal import PreprocessConfig
from myoreach.tasks import REGIONS, nearest_region

#: Confidence below which a decision becomes rest (the models' post-processing).
CHAIN_THRESHOLD: float = 0.5
#: Majority vote over this many decisions (5 × 25 ms).
CHAIN_VOTE: int = 5


def fill_regions(models: Mapping[str, IntentModel]) -> dict[str, IntentModel]:
    """Models for L, M and R: each region's own, else the nearest trained region's (the
    registry's rule, :func:`myoreach.tasks.nearest_region`).

    Raises:
        ValueError: no model at all, or a key that is not a region.
    """
    if not models:
        raise ValueError("need at least one trained region model")
    unknown = [r for r in models if r not in REGIONS]
    if unknown:
        raise ValueError(f"unknown region(s) {unknown}; expected {REGIONS}")
    out: dict[str, IntentModel] = {}
    for region in REGIONS:
        nearest = nearest_region(region, models)
        assert nearest is not None  # models holds at least one region
        out[region] = models[nearest]
    return out


def chain_config(
    mains_hz: float = 50.0, threshold: float = CHAIN_THRESHOLD, vote_k: int = CHAIN_VOTE
) -> HostConfig:
    """The host's pipeline settings with the site's notch and the post-processing."""
    return HostConfig(
        preprocess=PreprocessConfig(notch_hz=mains_hz), threshold=threshold, vote_k=vote_k
    )


class EmgChain:
    """Streaming EMG → intent with the host's pipeline.

    Args:
        models: fitted classifier per region name (at least one; see :func:`fill_regions`).
        config: pipeline settings (default :func:`chain_config`).
    """

    def __init__(self, models: Mapping[str, IntentModel], config: HostConfig | None = None) -> None:
        self.trained = tuple(r for r in REGIONS if r in models)
        self._models = dict(models)
        self.config = config or chain_config()
        self.pipeline = IntentPipeline(fill_regions(models), self.config)
        self.last: Decision | None = None

    def fresh(self) -> EmgChain:
        """The same models and settings with empty filter, window and vote states (a new
        session must not start from the previous one's EMG)."""
        return EmgChain(self._models, self.config)

    def push(self, chunk: NDArray[np.float32], xy: NDArray[np.float64]) -> Decision | None:
        """Process raw EMG ``chunk`` (n_samples, 11) [V] with the cursor at ``xy`` (2,) [m];
        returns the latest decision so far (None before the first full window).

        Raises:
            ValueError: the chunk does not have 11 channels.
        """
        c = np.asarray(chunk, dtype=np.float32)
        if c.ndim != 2 or c.shape[1] != self.pipeline.n_channels:
            raise ValueError(
                f"EMG chunk must have shape (n, {self.pipeline.n_channels}), got {c.shape}"
            )
        self.pipeline.set_cursor(xy)
        decisions = self.pipeline.process(c, time.monotonic())
        if decisions:
            self.last = decisions[-1]
        return self.last

    def intent(self) -> tuple[int, NDArray[np.float64]]:
        """(class 0..8, probabilities (9,)) of the latest decision; rest before any."""
        if self.last is None:
            return 0, np.eye(N_CLASSES)[0]
        return self.last.cls, np.asarray(self.last.probabilities, dtype=np.float64)
