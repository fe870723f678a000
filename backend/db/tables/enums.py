"""Closed sets of values stored as short strings with CHECK constraints (portable across SQLite/PostgreSQL)."""

from __future__ import annotations

import enum

from sqlalchemy import Enum


class Role(enum.StrEnum):
    admin = "admin"
    clinician = "clinician"
    technician = "technician"
    integration = "integration"


class Sex(enum.StrEnum):
    female = "female"
    male = "male"
    other = "other"
    unknown = "unknown"


class RobotKind(enum.StrEnum):
    sim = "sim"
    xarm = "xarm"


class CalibrationKind(enum.StrEnum):
    """What a ``sonospine.calibration/1`` document calibrates (its ``kind``)."""

    probe = "probe"  # image pixel <-> probe frame, image lag (per robot and probe)
    camera = "camera"  # depth camera -> robot extrinsic (per robot and camera)


class ScanState(enum.StrEnum):
    queued = "queued"  # validated, nothing moving yet
    running = "running"  # a worker is driving the robot
    stopping = "stopping"  # a controlled stop was asked for; the worker is retracting
    done = "done"
    aborted = "aborted"


ACTIVE_SCAN_STATES = (ScanState.running, ScanState.stopping)
FINAL_SCAN_STATES = (ScanState.done, ScanState.aborted)


class ForceSource(enum.StrEnum):
    preset = "preset"
    explicit = "explicit"


class ScanEventKind(enum.StrEnum):
    state = "state"
    safety = "safety"
    command = "command"
    error = "error"


class SessionState(enum.StrEnum):
    recording = "recording"
    stopped = "stopped"


class SubjectKind(enum.StrEnum):
    phantom = "phantom"
    patient = "patient"


class GainModelState(enum.StrEnum):
    fitting = "fitting"
    ready = "ready"
    failed = "failed"


def db_enum(cls: type[enum.StrEnum], name: str) -> Enum:
    return Enum(
        cls,
        name=name,
        native_enum=False,
        create_constraint=True,
        length=16,
        values_callable=lambda members: [m.value for m in members],
        validate_strings=True,
    )
