"""The patient view of the paper's Figs. 13 and 25, drawn in a viser scene.

The workspace rectangle, the path, the black targets 0–8 with their numbers, and the red
cursor with its trail, all in the horizontal plane of the robot base frame at height ``z``
[m]. The same drawing serves the clinician's 3D scene (on the table under the UR5) and the
patient screen (seen from straight above, scaled up by the camera).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import viser
from numpy.typing import NDArray

from myoreach.tasks import DEFAULT_WORKSPACE, TARGETS, TaskPath, Workspace

WORKSPACE_COLOR = (150, 150, 150)
PATH_COLOR = (40, 90, 200)
TARGET_COLOR = (0, 0, 0)
#: The target the patient is asked to push towards.
HIGHLIGHT_COLOR = (20, 170, 60)
CURSOR_COLOR = (220, 20, 20)
TRAIL_COLOR = (240, 110, 110)


def _segments(points: NDArray[np.float64], z: float) -> NDArray[np.float32]:
    """Consecutive point pairs of a 2D polyline (n, 2) as line segments (n-1, 2, 3)."""
    p3 = np.column_stack([points, np.full(points.shape[0], z)]).astype(np.float32)
    return np.stack([p3[:-1], p3[1:]], axis=1)


def _decimate(points: NDArray[np.float64], max_points: int = 400) -> NDArray[np.float64]:
    """At most ``max_points`` of ``points`` (n, 2), keeping the first and last."""
    if points.shape[0] <= max_points:
        return points
    idx = np.unique(np.linspace(0, points.shape[0] - 1, max_points).round().astype(int))
    return points[idx]


class PatientViewScene:
    """Scene nodes of the patient view under ``root`` in ``scene``.

    Args:
        scene: ``server.scene`` or ``client.scene``.
        root: scene-node prefix, e.g. ``"/patient_view"``.
        z: height of the drawing plane in the robot base frame [m].
        size: scale of markers: target radius [m] (cursor and lines scale with it).
    """

    def __init__(
        self,
        scene: viser.SceneApi,
        root: str = "/patient_view",
        z: float = 0.0,
        size: float = 0.008,
        workspace: Workspace = DEFAULT_WORKSPACE,
    ) -> None:
        self.scene = scene
        self.root = root
        self.z = z
        self.size = size
        lo, hi = workspace.lower, workspace.upper
        corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
        scene.add_line_segments(
            f"{root}/workspace",
            _segments(np.vstack([corners, corners[:1]]), z),
            colors=WORKSPACE_COLOR,
            thickness=size * 0.4,
        )
        self.targets = [
            scene.add_icosphere(
                f"{root}/target_{k}",
                radius=size,
                color=TARGET_COLOR,
                position=(float(x), float(y), z),
            )
            for k, (x, y) in enumerate(TARGETS)
        ]
        for k in range(len(TARGETS)):
            scene.add_label(
                f"{root}/target_{k}/label",
                str(k),
                position=(0.0, size * 2.2, 0.0),
                font_size_mode="scene",
                font_scene_height=size * 2.5,
                anchor="bottom-center",
            )
        self._last: tuple[float, float, int, float, float] | None = None
        self._highlighted: int | None = None
        self.path_node: viser.LineSegmentsHandle | None = None
        self.trail_node: viser.LineSegmentsHandle | None = None
        self.cursor = scene.add_icosphere(
            f"{root}/cursor", radius=size * 1.2, color=CURSOR_COLOR, position=(0.0, -0.525, z)
        )

    def highlight(self, target: int | None) -> None:
        """Show ``target`` (0..8) in green, larger; the others black (``None``: none)."""
        if target == self._highlighted:
            return
        if self._highlighted is not None:
            old = self.targets[self._highlighted]
            old.color, old.radius = TARGET_COLOR, self.size
        if target is not None:
            new = self.targets[target]
            new.color, new.radius = HIGHLIGHT_COLOR, self.size * 1.8
        self._highlighted = target

    def show_path(self, path: TaskPath | None) -> None:
        """Draw ``path`` (replacing the previous one), or remove it for None."""
        if self.path_node is not None:
            self.path_node.remove()
            self.path_node = None
        if path is not None:
            self.path_node = self.scene.add_line_segments(
                f"{self.root}/path",
                _segments(_decimate(path.points), self.z - 0.001),
                colors=PATH_COLOR,
                thickness=self.size * 0.5,
            )

    def update(self, cursor_xy: NDArray[np.float64], trail: Sequence[NDArray[np.float64]]) -> None:
        """Move the cursor to ``cursor_xy`` (2,) [m] and redraw the trail (points (2,) [m]).

        Nothing is sent when neither the cursor nor the trail changed since the last call.
        """
        tail = trail[-1] if len(trail) else (0.0, 0.0)
        key = (float(cursor_xy[0]), float(cursor_xy[1]), len(trail), float(tail[0]), float(tail[1]))
        if key == self._last:
            return
        self._last = key
        self.cursor.position = (float(cursor_xy[0]), float(cursor_xy[1]), self.z)
        if self.trail_node is not None:
            self.trail_node.remove()
            self.trail_node = None
        if len(trail) >= 2:
            self.trail_node = self.scene.add_line_segments(
                f"{self.root}/trail",
                _segments(_decimate(np.asarray(trail), 200), self.z + 0.001),
                colors=TRAIL_COLOR,
                thickness=self.size * 0.5,
            )
