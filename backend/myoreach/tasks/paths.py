"""The four test paths of section 4.2 (Fig. 24): circle, CO-PTP, sine 1, sine 2.

All lie in the horizontal plane of the robot base frame [m]:

- ``circle``: radius 0.1 m at the workspace centre, traced clockwise seen from above starting
  at target 1 (the forward point), i.e. through targets 1, 2, …, 8 in class order, back to 1.
  L = 2π·0.1 m.
- ``co-ptp``: centre → target 1 → centre → target 2 → … → target 8 → centre (16 straight legs
  of 0.1 m, L = 1.6 m).
- ``sine1``: y = 0.1 sin(10πx) − 0.525, x from −0.2 to 0.2 m (left to right).
- ``sine2``: y = 0.1 sin(5πx) − 0.525, x from −0.2 to 0.2 m.

The sine lengths are closed-form elliptic integrals (:func:`sine_arc_length`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cache
from typing import Final, Literal, get_args

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ellipeinc

from myoreach.tasks.directions import TARGET_RADIUS, TARGETS
from myoreach.tasks.polyline import PolylineDistance, cumulative_length, densify, point_at
from myoreach.tasks.workspace import WORKSPACE_CENTER

PathName = Literal["circle", "co-ptp", "sine1", "sine2"]

#: Valid path names, in the paper's order.
PATH_NAMES: Final[tuple[PathName, ...]] = get_args(PathName)

#: Largest distance between a polyline segment and the ideal curve (chord error) [m].
CHORD_TOLERANCE: Final[float] = 1e-6
#: Longest polyline segment [m] (on straight or nearly straight stretches).
MAX_STEP: Final[float] = 2e-3

SINE_AMPLITUDE: Final[float] = 0.1
SINE_X_RANGE: Final[tuple[float, float]] = (-0.2, 0.2)
#: Wavenumber of each sine path [rad/m]: y = A sin(k x) + y_c.
SINE_WAVENUMBERS: Final[dict[str, float]] = {"sine1": 10.0 * np.pi, "sine2": 5.0 * np.pi}


@dataclass(frozen=True, eq=False)
class TaskPath:
    """A test path as a dense polyline in the robot base frame.

    Attributes:
        name: path name (one of :data:`PATH_NAMES`).
        points: vertices (n, 2) [m], in the order the path is traced (read-only).
        length: length L of the ideal curve [m] (the polyline, within 1 µm of the curve, is up
            to 5e-6·L shorter).
        closed: True if the path ends where it starts (circle, CO-PTP).
        arc: arc length at each vertex (n,) [m], from 0 to the polyline length.
    """

    name: str
    points: NDArray[np.float64]
    length: float
    closed: bool
    arc: NDArray[np.float64] = field(init=False, repr=False)
    _distance: PolylineDistance = field(init=False, repr=False)

    def __post_init__(self) -> None:
        pts = np.array(self.points, dtype=np.float64)
        if pts.ndim != 2 or pts.shape[0] < 2 or pts.shape[1] != 2:
            raise ValueError(f"path points must have shape (n >= 2, 2), got {pts.shape}")
        if not np.all(np.isfinite(pts)):
            raise ValueError("path points must be finite")
        pts.setflags(write=False)
        arc = cumulative_length(pts)
        arc.setflags(write=False)
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "arc", arc)
        object.__setattr__(self, "_distance", PolylineDistance(pts))

    @property
    def start(self) -> NDArray[np.float64]:
        """First point of the path [m], shape (2,)."""
        return self.points[0].copy()

    @property
    def end(self) -> NDArray[np.float64]:
        """Last point of the path [m], shape (2,)."""
        return self.points[-1].copy()

    @property
    def polyline_length(self) -> float:
        """Length of the polyline itself [m]."""
        return float(self.arc[-1])

    def point_at(self, s: float) -> NDArray[np.float64]:
        """Point at arc length ``s`` [m] along the path (clipped to [0, length]), shape (2,)."""
        return point_at(self.points, self.arc, s)

    def points_at(self, s: ArrayLike) -> NDArray[np.float64]:
        """Points at arc lengths ``s`` (n,) [m] (clipped to the path) → (n, 2) [m]."""
        ss = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.arc[-1])
        if ss.ndim != 1:
            raise ValueError(f"arc lengths must have shape (n,), got {ss.shape}")
        return np.column_stack(
            [np.interp(ss, self.arc, self.points[:, 0]), np.interp(ss, self.arc, self.points[:, 1])]
        )

    def distance(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Exact distance [m] of each point of ``xy`` (n, 2) [m] to the polyline → (n,).

        A single point of shape (2,) is accepted and gives shape (1,).
        """
        q = np.asarray(xy, dtype=np.float64)
        if q.shape == (2,):
            q = q[None, :]
        if q.ndim != 2 or q.shape[1] != 2:
            raise ValueError(f"expected points of shape (n, 2), got shape {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError("points must be finite")
        return self._distance(q)


def sine_arc_length(amplitude: float, wavenumber: float, x0: float, x1: float) -> float:
    """Arc length [m] of y = A sin(k x) between x0 and x1 [m], in closed form.

    With a = A k and m = a² / (1 + a²): 1 + a² cos²(k x) = (1 + a²)(1 − m sin²(k x)), so
    ∫ sqrt(1 + a² cos²(k x)) dx = sqrt(1 + a²)/k · [E(k x | m)] from x0 to x1, E the
    incomplete elliptic integral of the second kind.
    """
    a = amplitude * wavenumber
    m = a * a / (1.0 + a * a)
    scale = np.sqrt(1.0 + a * a) / wavenumber

    def e(x: float) -> float:
        return float(ellipeinc(wavenumber * x, m))

    return float(scale * (e(x1) - e(x0)))


def _step_for_curvature(kappa: NDArray[np.float64]) -> NDArray[np.float64]:
    """Segment length [m] whose chord error (sagitta Δ²κ/8) is 90 % of the tolerance."""
    with np.errstate(divide="ignore"):
        step = 0.9 * np.sqrt(8.0 * CHORD_TOLERANCE / kappa)
    return np.minimum(step, MAX_STEP)


def _circle() -> TaskPath:
    step = float(_step_for_curvature(np.array([1.0 / TARGET_RADIUS]))[0])
    n = int(np.ceil(2.0 * np.pi * TARGET_RADIUS / step))
    theta = np.pi / 2.0 - np.linspace(0.0, 2.0 * np.pi, n + 1)  # clockwise from +y
    pts = WORKSPACE_CENTER + TARGET_RADIUS * np.column_stack([np.cos(theta), np.sin(theta)])
    pts[-1] = pts[0]
    return TaskPath("circle", pts, 2.0 * np.pi * TARGET_RADIUS, closed=True)


def _co_ptp() -> TaskPath:
    corners = [TARGETS[0]]
    for k in range(1, 9):
        corners += [TARGETS[k], TARGETS[0]]
    pts = densify(np.array(corners), MAX_STEP)  # straight legs: no chord error
    return TaskPath("co-ptp", pts, 16.0 * TARGET_RADIUS, closed=True)


def _sine(name: str) -> TaskPath:
    k = SINE_WAVENUMBERS[name]
    a = SINE_AMPLITUDE
    x0, x1 = SINE_X_RANGE
    length = sine_arc_length(a, k, x0, x1)
    # Vertices on the curve, spaced by the local curvature (short steps at the crests).
    xs = np.linspace(x0, x1, 100_001)
    dy = a * k * np.cos(k * xs)
    kappa = np.abs(a * k * k * np.sin(k * xs)) / (1.0 + dy * dy) ** 1.5
    ds_dx = np.sqrt(1.0 + dy * dy)
    # Vertex budget: ∫ ds / step(s), placed at whole numbers of it.
    dens = ds_dx / _step_for_curvature(kappa)
    budget = np.concatenate([[0.0], np.cumsum(0.5 * (dens[1:] + dens[:-1]) * np.diff(xs))])
    n = int(np.ceil(budget[-1]))
    x = np.interp(np.linspace(0.0, budget[-1], n + 1), budget, xs)
    x[0], x[-1] = x0, x1
    pts = np.column_stack([x, a * np.sin(k * x)]) + WORKSPACE_CENTER
    return TaskPath(name, pts, length, closed=False)


@cache
def _build(name: str) -> TaskPath:
    if name == "circle":
        return _circle()
    if name == "co-ptp":
        return _co_ptp()
    return _sine(name)


def get_path(name: str) -> TaskPath:
    """The test path called ``name`` (one of :data:`PATH_NAMES`); built once, then cached.

    Raises:
        ValueError: unknown name (the message lists the valid names).
    """
    if name not in PATH_NAMES:
        raise ValueError(f"unknown path {name!r}; valid paths: {', '.join(PATH_NAMES)}")
    return _build(name)


#: Arc lengths [m] of the 16 CO-PTP corners (targets and returns), handy for progress checks.
CO_PTP_CORNER_ARCS: Final[NDArray[np.float64]] = TARGET_RADIUS * np.arange(1, 17, dtype=float)
