"""The exceptions swarmsearch raises on purpose.

Every error a user can cause (bad input, an impossible request) is a
:class:`SwarmSearchError`; the command line turns it into one line on stderr and
a non-zero exit code.
"""

from __future__ import annotations


class SwarmSearchError(Exception):
    """Base class of every error swarmsearch raises deliberately."""


class InvalidInstanceError(SwarmSearchError, ValueError):
    """An instance (or its file) is malformed: the message names the field."""


class InvalidPlanError(SwarmSearchError, ValueError):
    """A plan (or its file) is malformed or does not fit its instance."""


class InfeasibleError(SwarmSearchError):
    """The request cannot be met, e.g. a UAV cannot even fly home."""


class UnsupportedError(SwarmSearchError):
    """A planner was asked for something it does not support."""


class TooLargeError(SwarmSearchError):
    """An instance is too big for the requested (exact) method."""
