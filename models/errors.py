"""The models package's exception tree: every error raised here derives from ``ModelsError``."""

from __future__ import annotations


class ModelsError(Exception):
    """Base of every error raised by ``models``."""


class SpecError(ModelsError, ValueError):
    """An input document (phantom spec, weights file, ...) fails validation; the message names the field."""
