"""Errors of ``models.curvature``; all derive from :class:`models.errors.ModelsError`."""

from __future__ import annotations

from models.errors import ModelsError


class CurvatureError(ModelsError):
    """The curvature cannot be measured (e.g. too few spinous-process detections); the message says what is missing."""
