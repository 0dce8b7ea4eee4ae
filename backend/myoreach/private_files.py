"""The data directory holds patient data: only its owner may read it.

:func:`make_private` is called whenever a process makes sure of its data directory
(:meth:`myoreach.settings.Settings.ensure_data_dir`): the directory and every directory in
it become 0700, every file 0600 (the database, its WAL and journal, logs, model files,
secrets, health files), fixed when found looser (a copy, an old install, another tool).
The process's umask becomes 077, so what it writes afterwards (SQLite's WAL, a new log, a
model) is private from the start.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

_DONE: set[Path] = set()


def make_private(root: Path) -> list[Path]:
    """Make ``root`` (a directory) and everything in it owner-only; once per process.

    Symbolic links are not followed (they are left as they are, and not entered).

    Args:
        root: the data directory (created 0700 if missing).

    Returns:
        The paths whose mode was tightened (empty on a second call).

    Raises:
        PermissionError: a path that is not this user's and is open to others.
    """
    os.umask(0o077)
    root = root.resolve()
    root.mkdir(mode=0o700, parents=True, exist_ok=True)
    if root in _DONE:
        return []
    fixed = [p for p in (root,) if _tighten(p, 0o700)]
    for dirpath, dirnames, filenames in os.walk(root):
        base = Path(dirpath)
        fixed += [base / d for d in dirnames if _tighten(base / d, 0o700)]
        fixed += [base / f for f in filenames if _tighten(base / f, 0o600)]
    _DONE.add(root)
    return fixed


def _tighten(path: Path, mode: int) -> bool:
    """Remove every permission of group and others from ``path`` (and keep the owner's
    within ``mode``); whether it changed. Links and vanished files are skipped."""
    try:
        st = path.lstat()
    except FileNotFoundError:
        return False
    if stat.S_ISLNK(st.st_mode):
        return False
    current = stat.S_IMODE(st.st_mode)
    wanted = current & mode
    if stat.S_ISDIR(st.st_mode):
        wanted |= 0o700  # the owner keeps entering it
    if wanted == current:
        return False
    try:
        os.chmod(path, wanted)
    except PermissionError as exc:  # another user's file: a person must fix it
        raise PermissionError(
            f"{path} in the data directory cannot be made owner-only ({exc.strerror}): "
            "give it to the station's user, or remove it"
        ) from exc
    return True
