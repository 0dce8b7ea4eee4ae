"""The one error type of the services layer: a request that breaks a rule wrote nothing."""

from __future__ import annotations

from typing import Literal

#: What kind of rule was broken: bad input, no such row, not allowed in the row's state.
ErrorKind = Literal["invalid", "not_found", "conflict"]


class RuleError(ValueError):
    """A request that breaks a rule; nothing was written.

    Attributes:
        kind: ``invalid`` (bad input), ``not_found`` (no such row) or ``conflict`` (not
            allowed in the row's state, or a unique value already taken).
    """

    def __init__(self, kind: ErrorKind, message: str) -> None:
        super().__init__(message)
        self.kind: ErrorKind = kind
