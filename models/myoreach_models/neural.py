"""Training and inference wrapper around the paper's networks (:mod:`myoreach_models.networks`).

Input conditioning (fitted on the training windows, stored with the model):

- ``window_norm``: divide each window by its RMS over all channels and samples and feed
  ``log(RMS)`` as one extra constant channel. The channel *pattern* then carries the class and
  one scalar carries the effort, which keeps the model stable when force levels change.
- per-channel standardisation (mean and standard deviation of the training windows).
- ``gain_augment``: during training each active-class window is multiplied by a random gain,
  log-uniform in ``[1/gain_augment, gain_augment]`` (1 = off): amplitude augmentation
  (:mod:`myoreach_models.augment`; rest windows keep their amplitude).
- ``channel_gain_sigma``: during training each channel of each window is multiplied by its own
  log-normal gain ``exp(N(0, sigma))`` (0 = off): re-placed electrodes between recording days.
"""

from __future__ import annotations

import copy
import os
import pickle
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import numpy.typing as npt
import torch
from rich.console import Console
from rich.progress import Progress
from torch import nn

from myoreach_models.augment import channel_gains, random_gains
from myoreach_models.classifier import ClassifierError, FitReport, IntentClassifier, Windows
from myoreach_models.hyperparameters import Hyperparameters
from myoreach_models.networks import NETWORKS
from myoreach_models.stream_spec import StreamSpec

ARTIFACT_FORMAT = "myoreach-neural/1"
_EPS = 1e-12


@dataclass(frozen=True)
class TrainingOptions:
    """How a network is trained (beyond Table 1's hyperparameters).

    Attributes:
        epochs: Maximum passes over the training windows.
        patience: Stop after this many epochs without a better validation accuracy (0 = never).
        window_norm: Per-window RMS scaling plus a log-RMS channel (see module docstring).
        gain_augment: Upper gain of the amplitude augmentation (1.0 = off).
        rest_class: Label whose windows the augmentation never scales (None: scale all).
        channel_gain_sigma: Standard deviation of the per-channel log gain of the electrode
            augmentation (0.0 = off; applied to every class).
        seed: Seed of weight initialisation, shuffling and augmentation.
        threads: torch CPU threads (process-wide setting, applied at fit and predict time).
    """

    epochs: int = 30
    patience: int = 8
    window_norm: bool = False
    gain_augment: float = 1.0
    rest_class: int | None = 0
    channel_gain_sigma: float = 0.0
    seed: int = 0
    threads: int = 2

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.patience < 0 or self.threads < 1:
            raise ClassifierError(
                f"need epochs >= 1, patience >= 0, threads >= 1; got {self.epochs}, "
                f"{self.patience}, {self.threads}"
            )
        if self.gain_augment < 1.0:
            raise ClassifierError(f"gain_augment must be >= 1, got {self.gain_augment}")
        if not 0.0 <= self.channel_gain_sigma <= 2.0:
            raise ClassifierError(
                f"channel_gain_sigma must be in [0, 2], got {self.channel_gain_sigma}"
            )


class NeuralClassifier(IntentClassifier):
    """A torch network (``"cnn"`` or ``"mlcnn"``) behind the :class:`IntentClassifier` API."""

    architectures: ClassVar[tuple[str, ...]] = tuple(NETWORKS)

    def __init__(
        self,
        architecture: str = "mlcnn",
        hp: Hyperparameters | None = None,
        options: TrainingOptions | None = None,
    ) -> None:
        super().__init__()
        if architecture not in NETWORKS:
            raise ClassifierError(
                f"unknown network {architecture!r}; choose from {', '.join(NETWORKS)}"
            )
        self.network = architecture
        self.architecture = architecture
        self.hp = hp or Hyperparameters()
        self.options = options or TrainingOptions()
        self.net: nn.Module | None = None
        #: Called after each epoch with (epoch starting at 1, validation accuracy) when a
        #: validation set is given; may raise (e.g. ``optuna.TrialPruned``) to stop training.
        self.on_epoch: Callable[[int, float], None] | None = None
        self._mean: npt.NDArray[np.float32] | None = None
        self._std: npt.NDArray[np.float32] | None = None

    # conditioning ----------------------------------------------------------------------
    def _condition(self, w: Windows) -> Windows:
        """Window scaling (optional) then per-channel standardisation (if fitted)."""
        if self.options.window_norm:
            rms = np.sqrt(np.mean(np.square(w, dtype=np.float64), axis=(1, 2))) + _EPS
            scaled = (w / rms[:, None, None]).astype(np.float32)
            level = np.broadcast_to(
                np.log(rms).astype(np.float32)[:, None, None], (w.shape[0], 1, w.shape[2])
            )
            w = np.concatenate([scaled, level], axis=1)
        if self._mean is not None and self._std is not None:
            w = ((w - self._mean[None, :, None]) / self._std[None, :, None]).astype(np.float32)
        return w

    def _net_channels(self, n_channels: int) -> int:
        return n_channels + (1 if self.options.window_norm else 0)

    def _build(self, n_channels: int, length: int, n_classes: int) -> nn.Module:
        return NETWORKS[self.network](self._net_channels(n_channels), length, n_classes, self.hp)

    # training --------------------------------------------------------------------------
    def fit(
        self,
        windows: Windows,
        labels: npt.NDArray[np.integer[Any]],
        validation: tuple[Windows, npt.NDArray[np.integer[Any]]] | None = None,
        *,
        progress: bool = False,
    ) -> FitReport:
        """Train with Adam and cross-entropy; keep the weights of the best validation epoch.

        Args:
            windows: ``(n_windows, n_channels, length)`` preprocessed windows.
            labels: ``(n_windows,)`` integer class labels.
            validation: optional ``(windows, labels)`` for early stopping and reporting.
            progress: show a rich progress bar of the epochs.
        """
        t0 = time.perf_counter()
        w, y = self._check_fit_input(windows, labels)
        opts = self.options
        torch.set_num_threads(opts.threads)
        torch.manual_seed(opts.seed)
        rng = np.random.default_rng(opts.seed)
        self.classes_ = np.unique(y)
        self.input_shape = (int(w.shape[1]), int(w.shape[2]))
        yi = np.searchsorted(self.classes_, y)
        self._mean = self._std = None
        cond = self._condition(w)
        self._mean = cond.mean(axis=(0, 2)).astype(np.float32)
        self._std = (cond.std(axis=(0, 2)) + 1e-6).astype(np.float32)
        if opts.window_norm:
            # the log-RMS channel must keep a fixed scale under gain augmentation
            self._std[-1] = max(float(self._std[-1]), 0.5)
        val: tuple[torch.Tensor, npt.NDArray[np.int64]] | None = None
        if validation is not None:
            vw = self._check_predict_input(validation[0])
            val = (torch.from_numpy(self._condition(vw)), np.asarray(validation[1], np.int64))

        net = self._build(w.shape[1], w.shape[2], len(self.classes_))
        self.net = net
        wd = 2.0 * self.hp.l2_reg if self.hp.l2_reg else 0.0  # Keras-style L2 on the loss
        opt = torch.optim.Adam(net.parameters(), lr=self.hp.learning_rate, weight_decay=wd)
        loss_fn = nn.CrossEntropyLoss()
        yt = torch.from_numpy(yi)
        bs = int(self.hp.batch_size)
        history: list[dict[str, float]] = []
        best_acc, best_state, since_best = -1.0, copy.deepcopy(net.state_dict()), 0
        train_acc = 0.0
        console = Console(stderr=True)
        with Progress(console=console, disable=not progress, transient=True) as bar:
            task = bar.add_task(f"training {self.architecture}", total=opts.epochs)
            for epoch in range(opts.epochs):
                net.train()
                order = rng.permutation(len(w))
                total, correct, loss_sum = 0, 0, 0.0
                for start in range(0, len(order), bs):
                    idx = order[start : start + bs]
                    if len(idx) < 2:
                        continue  # batch norm needs two windows
                    xb = w[idx]
                    if opts.gain_augment > 1.0:
                        g = random_gains(y[idx], opts.gain_augment, rng, opts.rest_class)
                        xb = xb * g[:, None, None]
                    if opts.channel_gain_sigma > 0.0:
                        cg = channel_gains(len(idx), w.shape[1], opts.channel_gain_sigma, rng)
                        xb = xb * cg[:, :, None]
                    xt = torch.from_numpy(self._condition(xb))
                    logits = net(xt)
                    loss = loss_fn(logits, yt[idx])
                    opt.zero_grad()
                    loss.backward()
                    opt.step()
                    loss_sum += loss.item() * len(idx)
                    total += len(idx)
                    correct += int((logits.argmax(1) == yt[idx]).sum())
                train_acc = correct / max(total, 1)
                rec = {"epoch": float(epoch + 1), "loss": loss_sum / max(total, 1)}
                rec["train_accuracy"] = train_acc
                if val is not None:
                    acc = float(np.mean(self.classes_[self._predict_idx(val[0])] == val[1]))
                    rec["validation_accuracy"] = acc
                    if acc > best_acc:
                        best_acc, best_state, since_best = acc, copy.deepcopy(net.state_dict()), 0
                    else:
                        since_best += 1
                    if self.on_epoch is not None:
                        self.on_epoch(epoch + 1, acc)
                history.append(rec)
                bar.update(task, advance=1, description=f"{self.architecture} epoch {epoch + 1}")
                if val is not None and opts.patience and since_best >= opts.patience:
                    break
        if val is not None:
            net.load_state_dict(best_state)
        net.eval()
        return FitReport(
            train_accuracy=train_acc,
            validation_accuracy=best_acc if val is not None else None,
            history=history,
            seconds=time.perf_counter() - t0,
        )

    # inference -------------------------------------------------------------------------
    def _logits(self, x: torch.Tensor, batch: int = 1024) -> torch.Tensor:
        assert self.net is not None
        self.net.eval()
        with torch.inference_mode():
            return torch.cat([self.net(x[i : i + batch]) for i in range(0, len(x), batch)])

    def _predict_idx(self, x: torch.Tensor) -> npt.NDArray[np.int64]:
        return self._logits(x).argmax(1).numpy().astype(np.int64)

    def predict_proba(self, windows: Windows) -> npt.NDArray[np.float64]:
        """Softmax probabilities ``(n_windows, n_classes)``."""
        w = self._check_predict_input(windows)
        x = torch.from_numpy(self._condition(w))
        return torch.softmax(self._logits(x), dim=1).double().numpy()

    def hyperparameters(self) -> dict[str, Any]:
        """Table 1 hyperparameters plus training options."""
        return {**self.hp.to_dict(), "training": asdict(self.options)}

    # persistence -----------------------------------------------------------------------
    def save(self, path: Path) -> None:
        """Write weights and metadata with ``torch.save`` (loadable with ``weights_only``)."""
        if self.net is None or self.classes_ is None or self.input_shape is None:
            raise ClassifierError(f"{self.architecture} model is not fitted")
        assert self._mean is not None and self._std is not None
        torch.save(
            {
                "format": ARTIFACT_FORMAT,
                "architecture": self.architecture,
                "network": self.network,
                "hp": self.hp.to_dict(),
                "options": asdict(self.options),
                "classes": [int(c) for c in self.classes_],
                "input_shape": list(self.input_shape),
                "mean": torch.from_numpy(self._mean),
                "std": torch.from_numpy(self._std),
                "spec": self.spec.to_dict() if self.spec else None,
                "state_dict": self.net.state_dict(),
            },
            Path(path),
        )

    @classmethod
    def load(cls, path: Path) -> NeuralClassifier:
        """Read a model written by :meth:`save`."""
        try:
            blob = torch.load(Path(path), map_location="cpu", weights_only=True)
        except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as exc:
            raise ClassifierError(f"cannot read network artifact {path}: {exc}") from exc
        if not isinstance(blob, dict) or blob.get("format") != ARTIFACT_FORMAT:
            raise ClassifierError(f"{path} is not a {ARTIFACT_FORMAT} artifact")
        model = cls(
            blob["network"],
            Hyperparameters.from_dict(blob["hp"]),
            TrainingOptions(**blob["options"]),
        )
        model.architecture = str(blob["architecture"])
        model.classes_ = np.asarray(blob["classes"], dtype=np.int64)
        model.input_shape = (int(blob["input_shape"][0]), int(blob["input_shape"][1]))
        model._mean = blob["mean"].numpy()
        model._std = blob["std"].numpy()
        model.spec = StreamSpec.from_dict(blob["spec"]) if blob["spec"] else None
        net = model._build(model.input_shape[0], model.input_shape[1], len(model.classes_))
        net.load_state_dict(blob["state_dict"])
        net.eval()
        model.net = net
        return model


def default_threads() -> int:
    """A polite torch thread count for a shared machine: at most 2."""
    return max(1, min(2, os.cpu_count() or 1))
