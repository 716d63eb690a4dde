"""Small validators shared by the physics and the analyses: each returns the list of every problem found.

Pure Python: this module imports nothing.
"""
from __future__ import annotations

import math

__all__ = ["positive_problems"]


def positive_problems(named_values) -> list:
    """One message for each value that is not a finite real number > 0.

    Parameters
    ----------
    named_values : iterable of (str, object)
        (name, value) pairs; the name goes into the message.

    Returns
    -------
    list of str
        E.g. ``["speed must be > 0, got -1.0"]``; empty when every value is acceptable.
    """
    return [f"{name} must be > 0, got {value!r}" for name, value in named_values
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0)]
