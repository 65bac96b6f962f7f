"""The base of every error :mod:`labeler` raises on bad input.

One home, below every other module of the package: each module's error
(``MarkerSetFileError``, ``TrialFileError``, ``GroupSpecError``, ...)
subclasses :class:`LabelerError`, a ``ValueError``, so that ``labeler`` prints
any of them as one line (:mod:`body_models.commandline`). The labeler never
raises for a frame's content: dropouts and ghosts are data.
"""
from __future__ import annotations

import numpy as np

__all__ = ["LabelerError", "frame_points"]


class LabelerError(ValueError):
    """Bad arguments to the labeler (never raised for a frame's content); base of the package's errors."""


def frame_points(points, where: str, error: type = LabelerError) -> np.ndarray:
    """One frame's points as a (K, 3) float64 array, or ``error`` naming ``where`` and what arrived.

    The one check of a frame's points, shared by the per-frame search
    (``label_frame(points)``) and the causal labeler (``push(points)``).

    Examples
    --------
    >>> frame_points([], "push(points)").shape
    (0, 3)
    >>> try:
    ...     frame_points([[1, 2]], "push(points)")
    ... except LabelerError as exc:
    ...     print(exc)
    push(points): expected shape (K, 3), got (1, 2)
    """
    try:
        pts = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise error(f"{where}: expected a (K, 3) float array, got {type(points).__name__}") from None
    if pts.size == 0:
        pts = pts.reshape(0, 3)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise error(f"{where}: expected shape (K, 3), got {pts.shape}")
    return pts
