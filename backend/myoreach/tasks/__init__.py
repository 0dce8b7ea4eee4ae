"""Task geometry: workspace and regions, intent directions and targets, test paths, progress.

Everything is in the horizontal plane of the robot base frame (z up), in metres.
"""

from myoreach.tasks.directions import (
    DIRECTION_ANGLES,
    DIRECTION_NAMES,
    DIRECTIONS,
    N_DIRECTIONS,
    TARGET_RADIUS,
    TARGETS,
    direction_class,
    direction_classes,
)
from myoreach.tasks.paths import (
    PATH_NAMES,
    PathName,
    TaskPath,
    get_path,
    sine_arc_length,
)
from myoreach.tasks.tracker import PathTracker, TrackerState
from myoreach.tasks.workspace import (
    DEFAULT_WORKSPACE,
    NEAREST_REGIONS,
    REGIONS,
    WORKSPACE_CENTER,
    WORKSPACE_SIZE,
    Region,
    Workspace,
    nearest_region,
)

__all__ = [
    "DEFAULT_WORKSPACE",
    "DIRECTIONS",
    "DIRECTION_ANGLES",
    "DIRECTION_NAMES",
    "NEAREST_REGIONS",
    "N_DIRECTIONS",
    "PATH_NAMES",
    "REGIONS",
    "TARGETS",
    "TARGET_RADIUS",
    "WORKSPACE_CENTER",
    "WORKSPACE_SIZE",
    "PathName",
    "PathTracker",
    "Region",
    "TaskPath",
    "TrackerState",
    "Workspace",
    "direction_class",
    "direction_classes",
    "get_path",
    "nearest_region",
    "sine_arc_length",
]
