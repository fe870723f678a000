"""Errors of ``models.reconstruction``; all derive from :class:`models.errors.ModelsError`."""

from __future__ import annotations

from models.errors import ModelsError, SpecError


class FramesFormatError(SpecError):
    """A frames directory (``sonospine.frames/1``) is missing, malformed or inconsistent; the message names the file
    and the field."""


class FrameError(SpecError):
    """A tracked frame has the wrong shape, dtype or pose; the message names the field and what is allowed."""


class ReconstructionError(ModelsError):
    """The frames cannot be compounded (e.g. none of them, or a volume larger than the allowed size)."""


class ReconstructionConfigError(ReconstructionError, ValueError):
    """A reconstruction setting is outside what is allowed; the message names the field and the range."""
