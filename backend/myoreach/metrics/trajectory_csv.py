"""Trajectory files: CSV with a header holding at least ``t,x,y`` (t [s], x and y [m])."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from myoreach.metrics.validation import as_trajectory

REQUIRED_COLUMNS = ("t", "x", "y")


class TrajectoryFileError(ValueError):
    """A trajectory file that is missing, malformed or not a valid trajectory."""


def read_trajectory_csv(path: Path) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Read times (n,) [s] and positions (n, 2) [m] from a CSV file; extra columns ignored.

    Raises:
        TrajectoryFileError: missing file, no header, missing column, non-numeric value,
            fewer than 3 rows, non-finite values or times not strictly increasing. The message
            is one line naming the file.
    """
    if not path.is_file():
        raise TrajectoryFileError(f"{path}: no such file")
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise TrajectoryFileError(f"{path}: empty file (expected a header t,x,y)")
            names = [h.strip().lower() for h in header]
            missing = [c for c in REQUIRED_COLUMNS if c not in names]
            if missing:
                raise TrajectoryFileError(
                    f"{path}: missing column(s) {', '.join(missing)}; header is {header}"
                )
            cols = [names.index(c) for c in REQUIRED_COLUMNS]
            rows: list[list[float]] = []
            for line_no, row in enumerate(reader, start=2):
                if not any(cell.strip() for cell in row):
                    continue  # blank line
                if len(row) <= max(cols):
                    raise TrajectoryFileError(f"{path}:{line_no}: too few fields in {row}")
                try:
                    rows.append([float(row[i]) for i in cols])
                except ValueError:
                    vals = [row[i] for i in cols]
                    raise TrajectoryFileError(
                        f"{path}:{line_no}: non-numeric value in t,x,y = {vals}"
                    ) from None
    except UnicodeDecodeError as exc:
        raise TrajectoryFileError(f"{path}: not a text CSV file ({exc.reason})") from None
    except OSError as exc:
        raise TrajectoryFileError(f"{path}: cannot read: {exc.strerror}") from None
    data = np.array(rows, dtype=np.float64).reshape(-1, 3)
    try:
        return as_trajectory(data[:, 0], data[:, 1:])
    except ValueError as exc:
        raise TrajectoryFileError(f"{path}: {exc}") from None


def write_trajectory_csv(path: Path, t: ArrayLike, xy: ArrayLike) -> None:
    """Write times (n,) [s] and positions (n, 2) [m] as a ``t,x,y`` CSV file."""
    tt, p = as_trajectory(t, xy)
    np.savetxt(
        path,
        np.column_stack([tt, p]),
        delimiter=",",
        header="t,x,y",
        comments="",
        fmt="%.9g",
    )
