"""The one home of the labeler's marker status codes.

Every module that writes or reads a marker's status (the search, the
trajectory pass, the metrics, the trial files, the CLI) uses :class:`Status`;
the ``STATUS_*`` names are the same members, for code that spells them so.
Arrays of statuses stay ``int8`` (``Status`` is an ``IntEnum``: its members
compare and index as the integers 0..3).
"""
from __future__ import annotations

from enum import IntEnum

__all__ = ["Status", "STATUS_OBSERVED", "STATUS_ESTIMATED", "STATUS_MISSING", "STATUS_AMBIGUOUS", "STATUS_NAMES"]


class Status(IntEnum):
    """Status of a marker in a frame's answer.

    >>> int(Status.AMBIGUOUS), Status(1).name
    (3, 'ESTIMATED')
    """

    OBSERVED = 0
    """The marker was matched to an observed point."""
    ESTIMATED = 1
    """Not observed; position estimated from its group's located markers."""
    MISSING = 2
    """Not observed and not estimable (position NaN)."""
    AMBIGUOUS = 3
    """Its group fits the points in several ways that nothing tells apart (position NaN, no point labeled)."""


STATUS_OBSERVED = Status.OBSERVED
STATUS_ESTIMATED = Status.ESTIMATED
STATUS_MISSING = Status.MISSING
STATUS_AMBIGUOUS = Status.AMBIGUOUS
STATUS_NAMES = tuple(s.name.lower() for s in Status)
"""("observed", "estimated", "missing", "ambiguous"), indexed by the code."""
