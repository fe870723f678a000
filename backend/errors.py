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
    headers: dict[str, str] | None = None  # sent with the error response (e.g. ``Retry-After``)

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


class InvalidGrant(Unauthorized):
    """A token request whose credentials (password, refresh token, client secret) do not hold; OAuth2's codes
    (``invalid_grant``, ``invalid_client``, ``invalid_scope``, ``unsupported_grant_type``) are the ``code``."""

    def __init__(self, message: str, code: str = "invalid_grant", status_code: int = 401) -> None:
        super().__init__(message)
        self.code, self.status_code = code, status_code


class TooManyRequests(BackendError):
    """Throttled: too many attempts from this source or on this account; ``Retry-After`` says when to retry."""

    status_code = 429
    code = "too_many_requests"

    def __init__(self, message: str, retry_after_s: int) -> None:
        super().__init__(message)
        self.retry_after_s = retry_after_s
        self.headers = {"Retry-After": str(retry_after_s)}


class AccountLocked(BackendError):
    """The account is locked after repeated failed sign-ins; an administrator unlocks it."""

    status_code = 423
    code = "account_locked"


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


class WeakPassword(InvalidInput):
    """A password the policy refuses; the message says why and never contains the password."""

    code = "weak_password"

    def __init__(self, allowed: str) -> None:
        BackendError.__init__(self, f"password is not allowed: {allowed}")
        self.field, self.value, self.allowed = "password", "(not shown)", allowed


class CalibrationRefused(InvalidInput):
    """A calibration document that is not this robot's, not a ``sonospine.calibration/1`` document, or holds values
    outside what is physically possible; the controller's own check says which."""

    code = "calibration_refused"

    def __init__(self, reason: str) -> None:
        BackendError.__init__(self, f"calibration refused, nothing was stored: {reason}")
        self.field, self.value, self.allowed = "document", "(see message)", reason


class AddressNotAllowed(InvalidInput):
    code = "address_not_allowed"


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


class SecondPersonRequired(Conflict):
    """A step that needs two people (e.g. approving a gain model) was asked by the person who did the first."""

    code = "second_person_required"


class InUse(Conflict):
    """A record is still referenced by others and cannot be deleted."""

    code = "in_use"


class Unavailable(BackendError):
    """A part the request needs is not installed or not running."""

    status_code = 503
    code = "unavailable"


class SignInBusy(TooManyRequests):
    """Every password-hashing slot is taken (a flood of sign-ins): a global limit on sign-ins in progress, answered
    like any throttle (429, ``Retry-After``) — the server itself is fine and answers everything else."""

    code = "sign_in_busy"

    def __init__(self, message: str, retry_after_s: int = 1) -> None:
        super().__init__(message, retry_after_s)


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
