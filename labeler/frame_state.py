"""The per-frame state of the search: what one frame's steps share and change.

:class:`FrameState` holds the frame's distance table
(:class:`labeler.distances.FrameTable`) and what the steps have decided so
far: the points used, the rigid groups assigned, the groups left ambiguous
and the markers placed one by one from their neighbours (children). It is
built by :func:`labeler.engine.label_points` for each frame and read and
changed by the steps of :mod:`labeler.engine` and :mod:`labeler.neighbours`
(plain functions of the frozen :class:`labeler.tables.SearchTables` and this
state); nothing in it outlives the frame.

What the steps derive from it is kept with it until the next change, so that
consecutive steps share one conversion: the dicts remember their arrays
(:meth:`Assignments.as_arrays`, :meth:`Children.as_arrays`,
:meth:`Children.observed`), :meth:`FrameState.located` the located markers,
:meth:`FrameState.poses` each group's pose per assignment (the skeleton
checks, the joint placement and the answer's estimates fit a pose once).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from labeler.distances import FrameTable
from labeler.joints import pose_cache
from labeler.status import Status

__all__ = ["FrameState", "Assignments", "Children"]

_OBSERVED = int(Status.OBSERVED)


class _Remembering(dict):
    """A dict that remembers its array form (``arrays``) until any change (then None).

    ``version`` counts the changes (so that what was derived from the dict can tell it is stale).
    """

    __slots__ = ("arrays", "version")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.arrays = None
        self.version = 0

    def __setitem__(self, key, value):
        self.arrays = None
        self.version += 1
        super().__setitem__(key, value)

    def __delitem__(self, key):
        self.arrays = None
        self.version += 1
        super().__delitem__(key)

    def pop(self, *args):
        self.arrays = None
        self.version += 1
        return super().pop(*args)

    def popitem(self):
        self.arrays = None
        self.version += 1
        return super().popitem()

    def setdefault(self, *args):
        self.arrays = None
        self.version += 1
        return super().setdefault(*args)

    def update(self, *args, **kwargs):
        self.arrays = None
        self.version += 1
        super().update(*args, **kwargs)

    def clear(self):
        self.arrays = None
        self.version += 1
        super().clear()

    def __ior__(self, other):
        self.arrays = None
        self.version += 1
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
            vals = list(self.values())
            self.arrays = (np.array(list(self), dtype=np.int64),
                           np.array([v[0] for v in vals], dtype=np.int64).reshape(len(vals), slots),
                           np.array([v[1] for v in vals], dtype=np.int64),
                           np.array([v[2] for v in vals], dtype=np.float64))
        return self.arrays


class Children(_Remembering):
    """Marker -> (point or -1, status code, confidence): a dict that remembers its arrays.

    ``arrays`` (set by :meth:`as_arrays`, None after any change) is ``(marker (H,),
    point (H,), status (H,) int64, confidence (H,) float64)`` in order; :meth:`observed`
    gives the children observed on a point.
    """

    __slots__ = ("_observed",)

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._observed = None

    def as_arrays(self):
        """The arrays of ``arrays`` (built once between changes)."""
        if self.arrays is None:
            vals = list(self.values())
            self.arrays = (np.array(list(self), dtype=np.int64), np.array([v[0] for v in vals], dtype=np.int64),
                           np.array([v[1] for v in vals], dtype=np.int64),
                           np.array([v[2] for v in vals], dtype=np.float64))
        return self.arrays

    def observed(self):
        """``(marker (H',), point (H',))`` int64 of the children observed on a point, in order (cached)."""
        cached = self._observed
        if cached is None or cached[0] != self.version:
            on = [(mk, p) for mk, (p, st, _) in self.items() if p >= 0 and st == _OBSERVED]
            cached = (self.version, np.array([x[0] for x in on], dtype=np.int64),
                      np.array([x[1] for x in on], dtype=np.int64))
            self._observed = cached
        return cached[1], cached[2]


_NONE = np.zeros(0, dtype=np.int64)  # never written


@njit(cache=True, nogil=True)
def _located(keys, rows, member_table, ch_m, ch_p):
    """:meth:`FrameState.located` on arrays (compiled): the assigned groups' observed markers in
    order (slot by slot), then the observed children; ``(marker (L,), point (L,), n_assigned)``."""
    n_a, s_n = rows.shape
    n = 0
    for r in range(n_a):
        for s in range(s_n):
            if rows[r, s] >= 0 and member_table[keys[r], s] >= 0:
                n += 1
    lm = np.empty(n + len(ch_m), np.int64)
    lp = np.empty(n + len(ch_m), np.int64)
    e = 0
    for r in range(n_a):
        for s in range(s_n):
            if rows[r, s] >= 0 and member_table[keys[r], s] >= 0:
                lm[e] = member_table[keys[r], s]
                lp[e] = rows[r, s]
                e += 1
    lm[n:] = ch_m
    lp[n:] = ch_p
    return lm, lp, n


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

    The derived arrays (:meth:`located`, :meth:`poses`) are kept with the state, so that the
    steps between two changes share them.
    """

    table: FrameTable
    used: np.ndarray
    assigned: Assignments = field(default_factory=Assignments)
    ambiguous: dict = field(default_factory=dict)
    children: Children = field(default_factory=Children)
    _located: tuple = field(default=None, repr=False)
    _poses: tuple = field(default=None, repr=False)

    def poses(self, n_groups: int, slots: int) -> tuple:
        """The frame's pose cache (:func:`labeler.joints.pose_cache`): each group's pose, fitted once per assignment."""
        if self._poses is None:
            self._poses = pose_cache(n_groups, slots)
        return self._poses

    def located(self, member_table: np.ndarray):
        """Everything located so far: ``(marker (L,), point (L,), n_assigned)`` int64.

        The assigned groups' observed markers in the order assigned (slot by slot), then
        the children observed on a point in the order placed; the first ``n_assigned``
        entries are the assigned groups'. Built once between changes of either dict.

        Parameters
        ----------
        member_table : (G, S) int64
            Markers of each group per slot, -1 past its last (:class:`labeler.tables.SearchTables`).
        """
        assigned, children = self.assigned, self.children
        key = (assigned.version, children.version)
        cached = self._located
        if cached is not None and cached[0] == key:
            return cached[1]
        if assigned:
            keys, rows = assigned.as_arrays(member_table.shape[1])[:2]
        else:
            keys, rows = _NONE, np.zeros((0, member_table.shape[1]), dtype=np.int64)
        ch_m, ch_p = children.observed() if children else (_NONE, _NONE)
        out = _located(keys, rows, member_table, ch_m, ch_p)
        self._located = (key, out)
        return out

    @classmethod
    def start(cls, table: FrameTable) -> "FrameState":
        """The state of a frame before any step: nothing used, nothing assigned."""
        return cls(table, np.zeros(len(table.x), dtype=bool))
