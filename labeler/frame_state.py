"""The per-frame state of the search: what one frame's steps share and change.

:class:`FrameState` holds the frame's distance table
(:class:`labeler.distances.FrameTable`) and what the steps have decided so
far: the points used, the rigid groups assigned, the groups left ambiguous
and the markers placed one by one from their neighbours (children). It is
built by :func:`labeler.engine.label_points` for each frame and read and
changed by the steps of :mod:`labeler.engine` and :mod:`labeler.neighbours`
(plain functions of the frozen :class:`labeler.tables.SearchTables` and this
state); nothing in it outlives the frame.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from labeler.distances import FrameTable

__all__ = ["FrameState", "Assignments"]


class Assignments(dict):
    """Group -> (point per slot, confirmed markers, penalty): a dict that remembers its arrays.

    ``arrays`` is ``(groups (A,), assign (A, S), n_confirmed (A,), penalty (A,))`` of the
    whole dict in its order when a step that had them at hand set it (the selection), and
    None after any change: :func:`labeler.engine.assemble` then reads them instead of
    converting the dict back to arrays.
    """

    __slots__ = ("arrays",)

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.arrays = None

    def __setitem__(self, key, value):
        self.arrays = None
        super().__setitem__(key, value)

    def __delitem__(self, key):
        self.arrays = None
        super().__delitem__(key)

    def pop(self, *args):
        self.arrays = None
        return super().pop(*args)

    def popitem(self):
        self.arrays = None
        return super().popitem()

    def setdefault(self, *args):
        self.arrays = None
        return super().setdefault(*args)

    def update(self, *args, **kwargs):
        self.arrays = None
        super().update(*args, **kwargs)

    def clear(self):
        self.arrays = None
        super().clear()

    def __ior__(self, other):
        self.arrays = None
        return super().__ior__(other)


@dataclass(eq=False)
class FrameState:
    """Mutable state of one frame's search (K' usable points, S = largest group).

    Attributes
    ----------
    table : FrameTable
        The frame's points ``x (K', 3)`` mm, their input rows ``index (K',)`` and distances ``d (K', K')``.
    used : (K',) bool
        Points taken (or reserved) by an answer so far.
    assigned : Assignments (dict of int -> (tuple of int (S,), int, float))
        Group -> (point per group slot, -1 unseen; confirmed markers; penalty), in the order decided.
    ambiguous : dict of int -> list of tuple of int (S,)
        Group -> its equally good assignments (an all -1 assignment: the group absent in that answer).
    children : dict of int -> (int, int, float)
        Marker placed from its neighbours -> (point or -1, status code, confidence), in the order placed.
    """

    table: FrameTable
    used: np.ndarray
    assigned: Assignments = field(default_factory=Assignments)
    ambiguous: dict = field(default_factory=dict)
    children: dict = field(default_factory=dict)

    @classmethod
    def start(cls, table: FrameTable) -> "FrameState":
        """The state of a frame before any step: nothing used, nothing assigned."""
        return cls(table, np.zeros(len(table.x), dtype=bool))
