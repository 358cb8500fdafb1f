"""The library's exception for bad input, as distinct from a failure of its own.

A caller that hands the library a track, an argument or a race set-up that cannot be used
gets an :class:`InputError` (a :class:`ValueError`, so ``except ValueError`` still works):
:class:`racing_lib.track.TrackError` and :class:`racing_lib.simulation.GridError` are
kinds of it. The ``racing-lib`` command exits with status 2 on it and with status 1 on
anything else (a solve that failed, a bug), so that a script can tell "fix your input"
from "report this".
"""

from __future__ import annotations

import math
import re

__all__ = ["InputError", "read_number"]

# A number as people and CSV files write it: ASCII digits, an optional point and exponent.
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


class InputError(ValueError):
    """The caller's input cannot be used; the message is one line naming the input."""


def read_number(text: str) -> float:
    """The finite number written in ``text`` (CSV fields and CLI options alike).

    Only ASCII numbers are read: Python's ``float`` would also take full-width or other
    Unicode digits, underscores, ``nan`` and ``inf``.

    Raises:
        ValueError: what was expected and what was found, e.g. ``expected a finite number,
            got 'nan'`` (a message's tail, for the caller to prefix with the input's name).

    Example:
        >>> read_number("1.5e2")
        150.0
    """
    if not text.isascii():
        char = next(c for c in text if not c.isascii())
        raise ValueError(
            f"expected a finite number in ASCII digits (0-9), got {text!r} (non-ASCII "
            f"character {char!r}, U+{ord(char):04X})"
        )
    value = float(text) if _NUMBER.fullmatch(text) else math.nan
    if not math.isfinite(value):  # also an overflow such as 1e999
        raise ValueError(f"expected a finite number, got {text!r}")
    return value
