"""The backend's exception tree: every error a service raises derives from ``BackendError``.

Each class carries the HTTP status it maps to, so routers stay thin: the app's exception handler turns any
``BackendError`` into ``{"detail": message, "code": code}`` with that status. Messages say what was given and
what is allowed, so the person (or the hospital system) reading them can act.
"""

from __future__ import annotations


class BackendError(Exception):
    """Base of every error raised by ``backend``."""

    status_code = 400
    code = "bad_request"

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class ConfigError(BackendError):
    """A setting is outside what is allowed; the service refuses to start with it."""

    status_code = 500
    code = "config_error"


class Unauthorized(BackendError):
    status_code = 401
    code = "unauthorized"


class Forbidden(BackendError):
    status_code = 403
    code = "forbidden"


class NotFound(BackendError):
    status_code = 404
    code = "not_found"

    def __init__(self, what: str, key: object) -> None:
        super().__init__(f"{what} {key!r} does not exist")
        self.what, self.key = what, key


class Conflict(BackendError):
    """The request is well formed but clashes with the current state of the records."""

    status_code = 409
    code = "conflict"


class InvalidInput(BackendError):
    """A value is outside what is allowed (beyond what the request schema can express)."""

    status_code = 422
    code = "invalid_input"

    def __init__(self, field: str, value: object, allowed: str) -> None:
        super().__init__(f"{field}={value!r} is not allowed; {allowed}")
        self.field, self.value, self.allowed = field, value, allowed


class PresetOverlap(Conflict):
    code = "preset_overlap"


class ForceAboveCeiling(InvalidInput):
    code = "force_above_ceiling"


class RobotNotReady(Conflict):
    """The robot's kind is not yet driven end to end for what was asked (a scan, a teach session)."""


class RobotBusy(Conflict):
    code = "robot_busy"


class RobotStopped(Conflict):
    """The robot's stop is latched: nothing starts on it until a person acknowledges the stop."""

    code = "robot_stopped"


class InvalidTransition(Conflict):
    """The record's state does not allow this action (e.g. starting a scan that is already done)."""

    code = "invalid_transition"


class InUse(Conflict):
    """A record is still referenced by others and cannot be deleted."""

    code = "in_use"


class Unavailable(BackendError):
    """A part the request needs is not installed or not running."""

    status_code = 503
    code = "unavailable"


class WorkerError(BackendError):
    """The control worker could not be started or talked to."""

    status_code = 503
    code = "worker_error"


class ArchiveNotConfigured(Conflict):
    """No hospital archive is set up (``SONOSPINE_ARCHIVE__DICOMWEB_URL`` / ``__WORKLIST_HOST``)."""

    code = "archive_not_configured"


class ArchiveUnavailable(Unavailable):
    """The archive did not answer, or answered with a server error; the request can be tried again."""

    code = "archive_unavailable"


class ArchiveRejected(BackendError):
    """The archive answered but refused what was sent or asked (its reason is in the message)."""

    status_code = 502
    code = "archive_rejected"


class WorklistEntryInvalid(InvalidInput):
    """A worklist entry lacks what a scan needs (patient ID, name, birth date, height, weight)."""

    code = "worklist_entry_invalid"
