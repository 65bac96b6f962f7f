"""The error every body-model function raises on bad input.

One home, below every other module of :mod:`body_models`, so that the
readers (:mod:`body_models.meshfiles`), the segmentation
(:mod:`body_models.segments`) and the body itself (:mod:`body_models.mesh`)
raise the same class without importing each other.
"""
from __future__ import annotations

__all__ = ["BodyModelError"]


class BodyModelError(ValueError):
    """Bad input to a body model: names the file or parameter, what was expected and what arrived."""
