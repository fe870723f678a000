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


class RobotConnectionLost(RobotError):
    """The connection to the robot dropped while in use: nothing more can be sent to it."""


class ModelError(ControllerError):
    """The robot description (URDF) lacks something the controller needs, e.g. the probe frame."""


# --- safety layer (controller/safety) ---


class SafetyConfigError(ConfigError):
    """A safety limit is outside what is allowed (e.g. a stop force above the 30 N hard ceiling)."""


class ProtectionDisabled(SafetyConfigError):
    """A scan was asked to start while a protection is switched off; scans run with every protection on."""


# --- hardware drivers (controller/robots/xarm, controller/robots/ft300) ---


class XArmError(RobotError):
    """The xArm (or its SDK) refused, failed or reported a fault."""


class XArmSdkMissing(XArmError):
    """The optional ``xarm-python-sdk`` is not installed (``pip install .[xarm]``)."""


class XArmConnectFailed(XArmError):
    """The SDK could not reach the arm's controller."""


class XArmConnectionLost(XArmError, RobotConnectionLost):
    """The connection to the arm dropped while in use; the arm's own protections now hold it."""


class XArmCommandFailed(XArmError):
    """An SDK call returned a non-zero code."""


class XArmFaulted(XArmError):
    """The arm's controller reports an error; commands are refused until a person resets it."""


class XArmProtectionMismatch(XArmError):
    """The arm's own protections (collision sensitivity, reduced mode) did not read back as set."""


class XArmDoubleError(XArmError):
    """The xArm hardware double's wire (``controller.robots.xarm.double``) carried something it cannot take."""


class FT300Error(RobotError):
    """The Robotiq FT300 sensor could not be started or its stream is unusable."""


class QpError(ControllerError):
    """The inner-loop QP could not produce a command this tick (infeasible, iteration limit, non-finite data)."""

    def __init__(self, message: str, status: object = None) -> None:
        self.status = status
        super().__init__(message)


# --- the sensing boundary (controller/sensing) ---


class SensingError(ControllerError):
    """What the system measures of the patient (images, surface, region, calibrations) is missing or unusable."""


class UltrasoundSourceError(SensingError):
    """The ultrasound source could not start, sent something unusable, or stopped sending."""


class SurfaceError(SensingError):
    """The depth camera did not see the back well enough to plan the scan on it."""


class RegionError(SensingError):
    """The scan region marked by a person is not usable (wrong order, off the back, too short)."""


class CalibrationError(SensingError):
    """A calibration is missing, belongs to another robot or probe, or is outside what is physically possible."""


# --- interoperability with the lab's tools (controller/interop) ---


class InteropError(ControllerError):
    """A link to a lab tool (PLUS Server, 3D Slicer over OpenIGTLink) could not be opened or broke."""
