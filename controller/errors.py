"""The controller package's exception tree: every error raised here derives from ``ControllerError``.

Messages say what was expected and what is allowed, so the person reading them can act.
"""

from __future__ import annotations


class ControllerError(Exception):
    """Base of every error raised by ``controller``."""


class ConfigError(ControllerError, ValueError):
    """A configuration value is outside what is allowed; nothing has started moving."""


class UnknownChoice(ConfigError):
    """A name (robot kind, reference, solver) is not one of the allowed choices."""

    def __init__(self, field: str, value: object, allowed: tuple[str, ...]) -> None:
        self.field, self.value, self.allowed = field, value, allowed
        super().__init__(f"{field}={value!r} is not known; allowed: {', '.join(allowed)}")


class RobotError(ControllerError):
    """The robot (simulated or real) could not do what was asked."""


class RobotNotConnected(RobotError):
    """An operation needs ``connect()`` first."""


class ModelError(ControllerError):
    """The robot description (URDF) lacks something the controller needs, e.g. the probe frame."""
