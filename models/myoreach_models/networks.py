"""The paper's two networks (Fig. 19), in torch.

Both take a batch of windows ``(batch, n_channels, window_length)`` of the preprocessed signal
and return class logits ``(batch, n_classes)``. Channel count, window length and class count
are constructor arguments taken from the data, never constants.

- :class:`AlternatingCNN` (Fig. 19a): convolution and pooling layers alternate, then one
  dense layer, dropout and the output layer.
- :class:`MLCNN` (Fig. 19b): parallel convolution streams with different kernel sizes, each
  followed by a large pooling window; the streams are concatenated, then dense layers.
"""

from __future__ import annotations

import torch
from torch import nn

from myoreach_models.hyperparameters import Hyperparameters

#: Kernel sizes of the MLCNN's parallel streams [samples].
MLCNN_KERNELS: tuple[int, ...] = (3, 9, 27)


def _check_shape(n_channels: int, window_length: int, n_classes: int) -> None:
    if n_channels < 1 or window_length < 8 or n_classes < 2:
        raise ValueError(
            "need n_channels >= 1, window_length >= 8 and n_classes >= 2, got "
            f"{n_channels}, {window_length}, {n_classes}"
        )


class AlternatingCNN(nn.Module):
    """Alternating convolution / pooling CNN (Fig. 19a).

    conv(k=5, ``num_filters_1``) → pool 2 → conv(k=5, ``num_filters_1``) → pool 2 →
    conv(k=3, ``num_filters_2``) → pool 2 → conv(k=3, ``num_filters_2``) → global average
    pool → dense(``dense_units``) → dropout → dense(n_classes). Batch normalisation after each
    convolution keeps training short.
    """

    def __init__(
        self, n_channels: int, window_length: int, n_classes: int, hp: Hyperparameters
    ) -> None:
        super().__init__()
        _check_shape(n_channels, window_length, n_classes)
        f1, f2 = int(hp.num_filters_1), int(hp.num_filters_2)

        def block(c_in: int, c_out: int, k: int) -> list[nn.Module]:
            return [nn.Conv1d(c_in, c_out, k, padding=k // 2), nn.BatchNorm1d(c_out), nn.ReLU()]

        self.features = nn.Sequential(
            *block(n_channels, f1, 5),
            nn.MaxPool1d(2),
            *block(f1, f1, 5),
            nn.MaxPool1d(2),
            *block(f1, f2, 3),
            nn.MaxPool1d(2),
            *block(f2, f2, 3),
            nn.AdaptiveAvgPool1d(1),
            nn.Flatten(),
        )
        self.head = nn.Sequential(
            nn.Linear(f2, int(hp.dense_units)),
            nn.ReLU(),
            nn.Dropout(hp.dropout_rate),
            nn.Linear(int(hp.dense_units), n_classes),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(batch, n_classes)`` of windows ``(batch, n_channels, window_length)``."""
        return self.head(self.features(x))


class _Stream(nn.Module):
    """One MLCNN stream: conv(k) → large max pool → conv(k) → global max and mean pool."""

    def __init__(self, n_channels: int, window_length: int, f1: int, f2: int, k: int) -> None:
        super().__init__()
        pool = max(2, window_length // 8)  # the "large pooling window"
        self.body = nn.Sequential(
            nn.Conv1d(n_channels, f1, k, padding=k // 2),
            nn.BatchNorm1d(f1),
            nn.ReLU(),
            nn.MaxPool1d(pool, stride=max(1, pool // 2), ceil_mode=True),
            nn.Conv1d(f1, f2, 3, padding=1),
            nn.BatchNorm1d(f2),
            nn.ReLU(),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.body(x)
        return torch.cat([h.amax(dim=-1), h.mean(dim=-1)], dim=1)


class MLCNN(nn.Module):
    """Multi-stream CNN with large pooling windows (Fig. 19b).

    Parallel streams with kernel sizes :data:`MLCNN_KERNELS` (``num_filters_1`` then
    ``num_filters_2`` filters each, a max pool of about 1/8 of the window in between), merged
    by concatenation, then dense(``dense_units``) → dropout → dense(n_classes).
    """

    def __init__(
        self,
        n_channels: int,
        window_length: int,
        n_classes: int,
        hp: Hyperparameters,
        kernels: tuple[int, ...] = MLCNN_KERNELS,
    ) -> None:
        super().__init__()
        _check_shape(n_channels, window_length, n_classes)
        f1, f2 = int(hp.num_filters_1), int(hp.num_filters_2)
        self.streams = nn.ModuleList(
            [_Stream(n_channels, window_length, f1, f2, k) for k in kernels]
        )
        self.head = nn.Sequential(
            nn.Linear(2 * f2 * len(kernels), int(hp.dense_units)),
            nn.ReLU(),
            nn.Dropout(hp.dropout_rate),
            nn.Linear(int(hp.dense_units), n_classes),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits ``(batch, n_classes)`` of windows ``(batch, n_channels, window_length)``."""
        return self.head(torch.cat([s(x) for s in self.streams], dim=1))


#: Network classes by architecture name.
NETWORKS: dict[str, type[nn.Module]] = {"cnn": AlternatingCNN, "mlcnn": MLCNN}
