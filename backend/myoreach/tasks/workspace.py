"""The paper's horizontal workspace (section 3.2): 0.6 m (x) × 0.3 m (y), robot base frame.

The robot base frame has z up; x points to the patient's right, y away from the patient
(forward). The workspace centre is at (0, −0.525) m, as the sine paths of section 4.2 imply.
Regions L / M / R are the thirds of the workspace along x (left, middle, right); the host picks
the region classifier from the cursor's region.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Final, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

Region = Literal["L", "M", "R"]

#: Region names, left to right along +x.
REGIONS: Final[tuple[Region, ...]] = ("L", "M", "R")

#: The regions whose classifier a region without its own borrows, nearest first: M borders
#: L and R (L first); L and R are each other's far neighbours.
NEAREST_REGIONS: Final[dict[str, tuple[Region, ...]]] = {
    "L": ("M", "R"),
    "M": ("L", "R"),
    "R": ("M", "L"),
}


def nearest_region(region: str, available: Iterable[str]) -> str | None:
    """``region`` itself when ``available`` has it, else the nearest region that it has
    (:data:`NEAREST_REGIONS`); ``None`` when it has none.

    Raises:
        ValueError: ``region`` is not one of :data:`REGIONS`.
    """
    if region not in NEAREST_REGIONS:
        raise ValueError(f"unknown region {region!r}; expected one of {REGIONS}")
    have = set(available)
    return next((r for r in (region, *NEAREST_REGIONS[region]) if r in have), None)

#: Workspace centre (x, y) in the robot base frame [m].
WORKSPACE_CENTER: Final[NDArray[np.float64]] = np.array([0.0, -0.525])
WORKSPACE_CENTER.setflags(write=False)

#: Workspace extent (along x, along y) [m].
WORKSPACE_SIZE: Final[tuple[float, float]] = (0.6, 0.3)


def _as_point(xy: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(xy, dtype=np.float64)
    if p.shape != (2,):
        raise ValueError(f"expected one (x, y) point of shape (2,), got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ValueError(f"point must be finite, got {p.tolist()}")
    return p


def _as_points(xy: ArrayLike) -> NDArray[np.float64]:
    p = np.asarray(xy, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise ValueError(f"expected points of shape (n, 2), got shape {p.shape}")
    return p


@dataclass(frozen=True, eq=False)
class Workspace:
    """An axis-aligned rectangle of the horizontal plane.

    Attributes:
        center: (x, y) centre [m], shape (2,).
        size: extent (along x, along y) [m].
    """

    center: NDArray[np.float64] = field(default_factory=lambda: WORKSPACE_CENTER.copy())
    size: tuple[float, float] = WORKSPACE_SIZE

    def __post_init__(self) -> None:
        c = _as_point(self.center).copy()
        c.setflags(write=False)
        object.__setattr__(self, "center", c)
        sx, sy = (float(v) for v in self.size)
        if not (np.isfinite(sx) and np.isfinite(sy) and sx > 0 and sy > 0):
            raise ValueError(f"workspace size must be two positive lengths [m], got {self.size}")
        object.__setattr__(self, "size", (sx, sy))

    @property
    def lower(self) -> NDArray[np.float64]:
        """Corner with the smallest x and y [m], shape (2,)."""
        return self.center - 0.5 * np.asarray(self.size)

    @property
    def upper(self) -> NDArray[np.float64]:
        """Corner with the largest x and y [m], shape (2,)."""
        return self.center + 0.5 * np.asarray(self.size)

    def contains(self, xy: ArrayLike) -> bool:
        """Whether the point ``xy`` (shape (2,) [m]) lies in the workspace (borders included)."""
        p = _as_point(xy)
        return bool(np.all(p >= self.lower) and np.all(p <= self.upper))

    def contains_points(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """Vectorised :meth:`contains`: ``xy`` of shape (n, 2) [m] → (n,) bool."""
        p = _as_points(xy)
        return np.all((p >= self.lower) & (p <= self.upper), axis=1)

    def region_of(self, xy: ArrayLike) -> Region:
        """Region of the point ``xy`` (shape (2,) [m]): ``"L"``, ``"M"`` or ``"R"``.

        The thirds split x; y is ignored, and a point beyond the left (right) border is in
        ``"L"`` (``"R"``). The middle third includes both of its borders.
        """
        p = _as_point(xy)
        return REGIONS[int(self._region_index(p[None, :])[0])]

    def regions_of(self, xy: ArrayLike) -> list[Region]:
        """Vectorised :meth:`region_of`: ``xy`` of shape (n, 2) [m] → n region names."""
        return [REGIONS[int(i)] for i in self._region_index(_as_points(xy))]

    def _region_index(self, p: NDArray[np.float64]) -> NDArray[np.int64]:
        third = self.size[0] / 3.0
        x_left = self.lower[0] + third
        x_right = self.upper[0] - third
        idx = np.ones(p.shape[0], dtype=np.int64)
        idx[p[:, 0] < x_left] = 0
        idx[p[:, 0] > x_right] = 2
        return idx


#: The paper's workspace: centre (0, −0.525) m, 0.6 m × 0.3 m.
DEFAULT_WORKSPACE: Final[Workspace] = Workspace()
