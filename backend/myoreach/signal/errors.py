"""The one exception type of the signal chain."""

from __future__ import annotations


class SignalError(ValueError):
    """Bad input to the signal chain: wrong shape or channel count, NaN/inf, empty chunk,
    impossible filter configuration, unknown feature name or parameter.

    Raised before any state is changed, so a caller may catch it and go on.
    """
