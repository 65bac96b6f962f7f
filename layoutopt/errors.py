"""The base of every error :mod:`layoutopt` raises on bad input, and the command line's own.

One home, below every other module of the package: each module's error
(``LayoutFileError``, ``DesignError``, ``ExportError``, ...) subclasses
:class:`LayoutoptError`, a ``ValueError``, so that ``layoutopt`` prints any of
them as one line (:mod:`body_models.commandline`).
"""
from __future__ import annotations

__all__ = ["CommandLineError", "LayoutoptError"]


class LayoutoptError(ValueError):
    """Bad input to layoutopt: names the file, field or parameter, what was expected and what arrived."""


class CommandLineError(LayoutoptError):
    """Arguments that do not fit together (names the option, what was expected and what arrived)."""
