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
from itertools import chain

import numpy as np

from labeler.distances import FrameTable
from labeler.status import Status

__all__ = ["FrameState", "Assignments", "Children"]

_OBSERVED = int(Status.OBSERVED)


class _Remembering(dict):
    """A dict that remembers its array form (``arrays``) until any change (then None)."""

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


class Assignments(_Remembering):
    """Group -> (point per slot, confirmed markers, penalty): a dict that remembers its arrays.

    ``arrays`` is ``(groups (A,), assign (A, S), n_confirmed (A,), penalty (A,))`` of the
    whole dict in its order, set by :meth:`as_arrays` (or by a step that had them at hand:
    the selection), and None after any change, so that the steps between two changes
    share one conversion of the dict to arrays.
    """

    __slots__ = ()

    def as_arrays(self, slots: int):
        """``(groups (A,) int64, assign (A, S) int64, n_confirmed (A,) int64, penalty (A,) float64)``, in order."""
        if self.arrays is None:
            n = len(self)
            vals = list(self.values())
            self.arrays = (np.fromiter(self, dtype=np.int64, count=n),
                           np.fromiter(chain.from_iterable(v[0] for v in vals), dtype=np.int64,
                                       count=n * slots).reshape(n, slots),
                           np.fromiter((v[1] for v in vals), dtype=np.int64, count=n),
                           np.fromiter((v[2] for v in vals), dtype=np.float64, count=n))
        return self.arrays


class Children(_Remembering):
    """Marker -> (point or -1, status code, confidence): a dict that remembers its arrays.

    ``arrays`` (set by :meth:`as_arrays`, None after any change) is ``(marker (H,),
    point (H,), status (H,) int64, confidence (H,) float64, observed marker (H',),
    observed point (H',))``, the last two the children observed on a point, in order.
    """

    __slots__ = ()

    def as_arrays(self):
        """The arrays of ``arrays`` (built once between changes)."""
        if self.arrays is None:
            n = len(self)
            vals = list(self.values())
            mk = np.fromiter(self, dtype=np.int64, count=n)
            p = np.fromiter((v[0] for v in vals), dtype=np.int64, count=n)
            st = np.fromiter((v[1] for v in vals), dtype=np.int64, count=n)
            c = np.fromiter((v[2] for v in vals), dtype=np.float64, count=n)
            obs = (p >= 0) & (st == _OBSERVED)
            self.arrays = (mk, p, st, c, mk[obs], p[obs])
        return self.arrays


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
        Group -> (point per group slot, -1 unseen; confirmed markers; penalty), in the order decided
        (its arrays: :meth:`Assignments.as_arrays`).
    ambiguous : dict of int -> list of tuple of int (S,)
        Group -> its equally good assignments (an all -1 assignment: the group absent in that answer).
    children : Children (dict of int -> (int, int, float))
        Marker placed from its neighbours -> (point or -1, status code, confidence), in the order placed
        (its arrays: :meth:`Children.as_arrays`).
    """

    table: FrameTable
    used: np.ndarray
    assigned: Assignments = field(default_factory=Assignments)
    ambiguous: dict = field(default_factory=dict)
    children: Children = field(default_factory=Children)
    _located: tuple = field(default=None, repr=False)

    def located(self, member_table: np.ndarray):
        """Everything located so far: ``(marker (L,), point (L,), n_assigned)`` int64.

        The assigned groups' observed markers in the order assigned (slot by slot), then
        the children observed on a point in the order placed; the first ``n_assigned``
        entries are the assigned groups'. Built once between changes of either dict.

        Parameters
        ----------
        member_table : (G, S) int64
            Marker of each group slot, -1 padding (:class:`labeler.tables.SearchTables`).
        """
        s_n = member_table.shape[1]
        a_arr = self.assigned.as_arrays(s_n)
        c_arr = self.children.as_arrays()
        cached = self._located
        if cached is not None and cached[0] is a_arr and cached[1] is c_arr:
            return cached[2]
        keys, rows = a_arr[0], a_arr[1]
        mt = member_table[keys]
        seen = (rows >= 0) & (mt >= 0)
        lm_a, lp_a = mt[seen], rows[seen]
        if len(c_arr[4]):
            out = (np.concatenate([lm_a, c_arr[4]]), np.concatenate([lp_a, c_arr[5]]), len(lm_a))
        else:
            out = (lm_a, lp_a, len(lm_a))
        self._located = (a_arr, c_arr, out)
        return out

    @classmethod
    def start(cls, table: FrameTable) -> "FrameState":
        """The state of a frame before any step: nothing used, nothing assigned."""
        return cls(table, np.zeros(len(table.x), dtype=bool))
