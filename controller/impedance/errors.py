"""Errors of the impedance package; all derive from ``controller.errors.ControllerError``.

Every message names the field, the value found and what is allowed, so a technician can fix the input.
"""

from __future__ import annotations

from controller.errors import ConfigError, ControllerError


class ImpedanceError(ControllerError):
    """Base of the errors raised by ``controller.impedance``."""


class DemonstrationError(ImpedanceError, ValueError):
    """A demonstration (or a set of them) cannot be used: NaNs, wrong rate, mismatched frames, too few."""


class DemoSchemaError(DemonstrationError):
    """A demonstration file does not follow the ``sonospine.demo/1`` schema."""


class GainsSchemaError(ImpedanceError, ValueError):
    """A gains file is not a ``sonospine.gains/1`` document (or is one with invalid content)."""


class FitError(ImpedanceError):
    """GMM/EM could not be fitted to the data (degenerate data, no convergence when convergence is required)."""


class ImpedanceConfigError(ConfigError, ImpedanceError):
    """An impedance configuration value (K, ranges, damping ratio) is outside what is allowed."""
