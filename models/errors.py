"""The models package's exception tree: every error raised here derives from ``ModelsError``."""

from __future__ import annotations


class ModelsError(Exception):
    """Base of every error raised by ``models``."""


class SpecError(ModelsError, ValueError):
    """An input document (phantom spec, weights file, ...) fails validation; the message names the field."""


class PhantomFilesError(ModelsError):
    """A phantom folder is missing a file or its files disagree with each other."""


class WeightsMismatch(SpecError):
    """A weights file does not fit the network architecture; the message shows both shapes."""


class WeightsNotFound(ModelsError, FileNotFoundError):
    """A weights file that should ship inside the package (or was named) does not exist."""


class PoseError(ModelsError, ValueError):
    """A probe pose is not a proper 4×4 rigid transform, or is far outside the phantom."""


class AcousticParameterError(ModelsError, ValueError):
    """An ultrasound simulator parameter is outside its physical range; the message names field, value and range."""
