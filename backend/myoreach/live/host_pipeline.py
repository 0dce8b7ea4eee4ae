"""The host's intent pipeline, transport-free: EMG chunks in, intent decisions out.

streaming preprocessing (:class:`myoreach.signal.StreamingPreprocessor`) → sliding windows
(:class:`myoreach.signal.WindowBuffer`, 450 samples, increment 50) → the model of the
cursor's region (L/M/R) → post-processing (confidence rejection to rest, majority vote,
:class:`myoreach_models.postprocess.PostProcessor`). Each stage stamps the monotonic time it
finished, so the latency of every stage is measured on live data.

The output depends only on the samples, not on how they are cut into chunks.
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final, Literal, Protocol

import numpy as np
import numpy.typing as npt

from myoreach.channels import N_CHANNELS, N_CLASSES
from myoreach.signal import (
    DEFAULT_WINDOW_INCREMENT,
    DEFAULT_WINDOW_LENGTH,
    PreprocessConfig,
    StreamingPreprocessor,
    WindowBuffer,
)
from myoreach.tasks.workspace import REGIONS, Workspace
from myoreach_models.postprocess import PostProcessor

#: A window in which every channel's RMS (band-passed) is below this carries no EMG [V]
#: (skin and amplifier noise alone are about 1 µV): its decision is rest.
FLAT_RMS_V: Final[float] = 1e-7
#: The class of no movement.
REST_CLASS: Final[int] = 0


class HostConfigError(ValueError):
    """The host pipeline cannot be built with these models or settings."""


class IntentModel(Protocol):
    """What the host needs of a classifier (every ``IntentClassifier`` fits).

    ``predict_proba`` takes windows ``(n_windows, n_channels, length)`` float32 and returns
    ``(n_windows, n_classes)`` probabilities in ``classes_`` order.
    """

    classes_: npt.NDArray[np.int64] | None

    def predict_proba(self, windows: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
        """Class probabilities of each window."""
        ...


@dataclass(frozen=True)
class HostConfig:
    """Settings of the pipeline.

    Attributes:
        window: window length [samples].
        increment: hop between windows [samples].
        representation: windows are cut from the ``filtered`` signal or the ``envelope``.
        threshold: confidence below which a decision becomes rest (0 = never).
        vote_k: majority vote over the last ``k`` decisions.
        intensity_ref: envelope level (mean over channels) reported as intensity 1 [V, or
            MVC fraction when ``mvc`` is given].
        mvc: ``(n_channels,)`` MVC reference [V] normalising the envelope, or ``None``.
        preprocess: filter chain settings.
    """

    window: int = DEFAULT_WINDOW_LENGTH
    increment: int = DEFAULT_WINDOW_INCREMENT
    representation: Literal["filtered", "envelope"] = "filtered"
    threshold: float = 0.0
    vote_k: int = 1
    intensity_ref: float = 1e-4
    mvc: tuple[float, ...] | None = None
    preprocess: PreprocessConfig = field(default_factory=PreprocessConfig)


@dataclass
class Decision:
    """One post-processed intent.

    Attributes:
        cls: class 0..8.
        probabilities: ``(9,)`` probabilities by class label 0..8 (0 for classes the model
            does not know).
        intensity: EMG intensity in [0, 1].
        window_end_index: stream index of the window's last sample.
        region: region whose model classified it.
        stamps: stage name → monotonic time it finished [s].
    """

    cls: int
    probabilities: list[float]
    intensity: float
    window_end_index: int
    region: str
    stamps: dict[str, float]


class IntentPipeline:
    """One EMG stream's pipeline.

    Args:
        models: region (``L``, ``M``, ``R``) → model; a single entry ``"*"`` serves every
            region.
        config: pipeline settings.
        workspace: the workspace whose thirds are the regions.
        n_channels: channels of the stream.

    Raises:
        HostConfigError: a region without a model, or a model without classes.
    """

    def __init__(
        self,
        models: Mapping[str, IntentModel],
        config: HostConfig | None = None,
        workspace: Workspace | None = None,
        n_channels: int = N_CHANNELS,
    ) -> None:
        self.config = cfg = config or HostConfig()
        if "*" in models:
            models = {r: models["*"] for r in REGIONS}
        missing = [r for r in REGIONS if r not in models]
        if missing:
            raise HostConfigError(f"no model for region(s) {', '.join(missing)}")
        self._models = dict(models)
        self._post: dict[str, PostProcessor] = {}
        for region, model in self._models.items():
            if model.classes_ is None:
                raise HostConfigError(f"model of region {region} is not fitted")
            self._post[region] = PostProcessor(model.classes_, cfg.threshold, cfg.vote_k)
        self._pre = StreamingPreprocessor(cfg.preprocess, n_channels, cfg.mvc)
        self._win = WindowBuffer(n_channels, cfg.window, cfg.increment)
        self._env = WindowBuffer(n_channels, cfg.window, cfg.increment)
        self.workspace = workspace or Workspace()
        self.region = "M"
        self.n_channels = n_channels

    def set_cursor(self, xy: npt.ArrayLike) -> None:
        """Tell the pipeline where the end effector is (``(2,)`` [m]); picks the region."""
        region = self.workspace.region_of(xy)
        if region != self.region:
            self._post[region].reset()
            self.region = region

    def process(self, samples: npt.NDArray[np.float32], t_received: float) -> list[Decision]:
        """Run a chunk ``(n_samples, n_channels)`` [V] through every stage.

        Args:
            samples: the chunk (already validated).
            t_received: when the chunk arrived [s, monotonic].

        Returns:
            The decisions of the windows this chunk completes (in stream order).
        """
        first_end = self._win.next_end
        pre = self._pre.process(samples)
        t_pre = time.monotonic()
        source = pre.filtered if self.config.representation == "filtered" else pre.envelope
        windows = self._win.push(source)
        env_windows = self._env.push(pre.envelope)
        t_win = time.monotonic()
        if windows.shape[0] == 0:
            return []
        model = self._models[self.region]
        proba = np.asarray(model.predict_proba(windows.astype(np.float32)), dtype=np.float64)
        t_cls = time.monotonic()
        post = self._post[self.region]
        classes = post.classes
        # no signal on any channel (an amplifier off or unplugged, a stream of zeros): the
        # model's answer means nothing there, however confident; the patient rests
        flat = np.sqrt(np.mean(np.square(windows, dtype=np.float64), axis=2)).max(axis=1)
        flat_rows = flat < FLAT_RMS_V
        if flat_rows.any():
            proba[flat_rows] = np.where(classes == REST_CLASS, 1.0, 0.0)
        out: list[Decision] = []
        for i in range(windows.shape[0]):
            cls = post.update(proba[i])
            full = np.zeros(N_CLASSES)
            full[classes] = proba[i]
            level = float(np.mean(env_windows[i][:, -self.config.increment :]))
            out.append(
                Decision(
                    cls=cls,
                    probabilities=full.tolist(),
                    intensity=float(np.clip(level / self.config.intensity_ref, 0.0, 1.0)),
                    window_end_index=first_end + i * self.config.increment,
                    region=self.region,
                    stamps={},
                )
            )
        t_post = time.monotonic()
        for d in out:
            d.stamps = {
                "received": t_received,
                "preprocessed": t_pre,
                "windowed": t_win,
                "classified": t_cls,
                "postprocessed": t_post,
            }
        return out


def stage_latencies(stamps: Mapping[str, float], order: tuple[str, ...]) -> dict[str, Any]:
    """Durations between consecutive stamps in ``order`` [s] (missing stamps skipped)."""
    present = [k for k in order if k in stamps]
    return {f"{a}->{b}": stamps[b] - stamps[a] for a, b in itertools.pairwise(present)}
