"""Real-time labeling: push frames one at a time, get each frame's labels from the frames so far only.

:class:`OnlineLabeler` is the streaming interface of the causal labeler;
:func:`label_trial_online` (also ``Labeler.label_trial(points, online=True,
lag=L)``) pushes a whole trial through it. How it labels (trajectories
linked causally, a voted label per trajectory, a rigid pose and velocity
per group, recovery, bounded state) is described in :mod:`labeler.streaming`,
its engine.
"""
from __future__ import annotations

from labeler.search import FrameLabels, Labeler, LabelerError, TrialLabels
from labeler.streaming import ONLINE_DEFAULTS, LabelStream, StreamError, stream_trial

__all__ = ["OnlineLabeler", "label_trial_online", "ONLINE_DEFAULTS"]


class OnlineLabeler:
    """Causal labeler: push frames one at a time, get each frame's labels.

    Parameters
    ----------
    labeler : Labeler, MarkerSet or sequence of MarkerSet
        The per-frame search (a :class:`labeler.search.Labeler`), or the
        marker set(s) to build one with its defaults.
    lag : int
        Answer for frame t when frame t + ``lag`` arrives (0: at once).
    **options
        Options of the engine, :class:`labeler.streaming.LabelStream`
        (defaults in :data:`ONLINE_DEFAULTS`): ``max_gap``,
        ``link_gate_mm``, ``vote_power``, ``decay``, ``min_vote``,
        ``contradict_confidence``, ``pose_gate_mm``, ...

    Examples
    --------
    >>> import numpy as np
    >>> from labeler.markerset import markerset_from_positions
    >>> pos = [[0, 0, 0], [120, 0, 0], [0, 70, 0], [30, 20, 90]]
    >>> ms = markerset_from_positions(list("abcd"), {"g": list("abcd")}, pos)
    >>> online = OnlineLabeler(ms, lag=1)
    >>> frames = [np.array(pos, float)[[2, 0, 3, 1]] + [5.0 * t, 0, 0] for t in range(3)]
    >>> online.push(frames[0]) is None   # the answer of frame 0 comes with frame 1
    True
    >>> online.push(frames[1]).labels.tolist()
    [2, 0, 3, 1]
    >>> [r.labels.tolist() for r in online.flush()]
    [[2, 0, 3, 1]]
    """

    def __init__(self, labeler, *, lag: int = 0, **options):
        self.labeler = labeler if isinstance(labeler, Labeler) else Labeler(labeler)
        try:
            self._stream = LabelStream(self.labeler, lag=lag, **options)
        except StreamError as exc:
            raise LabelerError(str(exc)) from None

    @property
    def names(self) -> tuple:
        """Marker names (M,)."""
        return self.labeler.markerset.names

    @property
    def lag(self) -> int:
        """Frames an answer waits for."""
        return self._stream.lag

    @property
    def n_pending(self) -> int:
        """Frames pushed whose answer has not been returned yet (at most ``lag``)."""
        return self._stream.n_pending

    def reset(self) -> None:
        """Forget every trajectory, pose and pending frame (call :meth:`flush` first to keep them)."""
        self._stream.reset()

    def push(self, points, *, search: FrameLabels | None = None) -> FrameLabels | None:
        """Label one more frame.

        Parameters
        ----------
        points : (K, 3) float, mm
            The frame's points in any order; NaN rows are ignored.
        search : FrameLabels, optional
            The per-frame search's answer for these points
            (``labeler.label_frame(points)``), when already computed; by
            default it is computed here.

        Returns
        -------
        FrameLabels or None
            The answer for the frame pushed ``lag`` frames ago (this one when
            ``lag`` is 0); None while fewer than ``lag + 1`` frames were
            pushed since the start or the last :meth:`reset`. Never raises
            because of a frame's content.

        Raises
        ------
        LabelerError
            ``points`` is not a (K, 3) array, or ``search`` is not the answer
            for these points.
        """
        try:
            a = self._stream.push(points, search=search)
        except StreamError as exc:
            raise LabelerError(str(exc)) from None
        return None if a is None else self._frame_labels(a)

    def flush(self) -> list:
        """The answers of the frames still pending (the last ``lag``), oldest first.

        The labeler keeps its trajectories: pushing may go on.

        Returns
        -------
        list of FrameLabels
        """
        return [self._frame_labels(a) for a in self._stream.flush()]

    def _frame_labels(self, a) -> FrameLabels:
        return FrameLabels(a.labels, a.positions, a.status, a.confidence, self.names)


def label_trial_online(labeler, points, *, lag: int = 0, search: TrialLabels | None = None,
                       **options) -> TrialLabels:
    """Label a trial as a live system would: the frames pushed one by one to an :class:`OnlineLabeler`.

    Parameters
    ----------
    labeler : Labeler, MarkerSet, sequence of MarkerSet, or OnlineLabeler
        An :class:`OnlineLabeler` is reset first and keeps its own lag and
        options (``lag`` and ``options`` are then ignored).
    points : (T, K, 3) float, mm, or sequence of (K_t, 3) arrays
        Ragged frames are padded with NaN rows to the largest K.
    lag : int
    search : TrialLabels, optional
        Each frame's own search answer, already computed
        (``Labeler.label_trial(points, trajectories=False)`` with the same
        labeler, reset at the start): reused instead of searching again, and
        its ``elapsed_ms`` added to the push times.
    **options
        Further options of :class:`OnlineLabeler`.

    Returns
    -------
    TrialLabels
        The answer of each frame, exactly what pushing the frames one by one
        (then :meth:`OnlineLabeler.flush`) returns, after a reset;
        ``elapsed_ms[t]`` is the wall time of the push of frame t.
    """
    online = labeler if isinstance(labeler, OnlineLabeler) else OnlineLabeler(labeler, lag=lag, **options)
    if search is not None and not isinstance(search, TrialLabels):
        raise LabelerError(f"label_trial(search=...): expected a TrialLabels, got {type(search).__name__}")
    try:
        labels, positions, status, confidence, elapsed = stream_trial(online._stream, points, search=search)
    except StreamError as exc:
        raise LabelerError(str(exc)) from None
    return TrialLabels(labels, positions, status, confidence, online.names, elapsed)
