"""The library's exception for bad input, as distinct from a failure of its own.

A caller that hands the library a track, an argument or a race set-up that cannot be used
gets an :class:`InputError` (a :class:`ValueError`, so ``except ValueError`` still works):
:class:`racing_lib.track.TrackError` and :class:`racing_lib.simulation.GridError` are
kinds of it. The ``racing-lib`` command exits with status 2 on it and with status 1 on
anything else (a solve that failed, a bug), so that a script can tell "fix your input"
from "report this".
"""

from __future__ import annotations

__all__ = ["InputError"]


class InputError(ValueError):
    """The caller's input cannot be used; the message is one line naming the input."""
