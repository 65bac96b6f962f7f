"""The base of every error :mod:`labeler` raises on bad input.

One home, below every other module of the package: each module's error
(``MarkerSetFileError``, ``TrialFileError``, ``GroupSpecError``, ...)
subclasses :class:`LabelerError`, a ``ValueError``, so that ``labeler`` prints
any of them as one line (:mod:`body_models.commandline`). The labeler never
raises for a frame's content: dropouts and ghosts are data.
"""
from __future__ import annotations

__all__ = ["LabelerError"]


class LabelerError(ValueError):
    """Bad arguments to the labeler (never raised for a frame's content); base of the package's errors."""
