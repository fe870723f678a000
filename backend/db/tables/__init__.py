"""All tables; importing this module registers them on ``Base.metadata`` (alembic's target)."""

from backend.db.tables.archive import DicomInstance, ExportItem, ExportJob
from backend.db.tables.audit import AuditEvent
from backend.db.tables.auth import AuthSession, OAuthClient
from backend.db.tables.calibrations import RobotCalibration
from backend.db.tables.demonstrations import Demonstration, DemonstrationSession
from backend.db.tables.enums import (
    ACTIVE_SCAN_STATES,
    FINAL_SCAN_STATES,
    CalibrationKind,
    ForceSource,
    GainModelState,
    RobotKind,
    Role,
    ScanEventKind,
    ScanState,
    SessionState,
    Sex,
    SubjectKind,
)
from backend.db.tables.gain_models import GainModel
from backend.db.tables.patients import Patient
from backend.db.tables.presets import ForcePreset
from backend.db.tables.reviews import SIGNED_STATUSES, ReportVersion, ReviewStatus
from backend.db.tables.robots import Robot
from backend.db.tables.scans import Scan, ScanArtifact, ScanEvent
from backend.db.tables.users import User

__all__ = [
    "ACTIVE_SCAN_STATES",
    "FINAL_SCAN_STATES",
    "SIGNED_STATUSES",
    "AuditEvent",
    "AuthSession",
    "CalibrationKind",
    "Demonstration",
    "DemonstrationSession",
    "DicomInstance",
    "ExportItem",
    "ExportJob",
    "ForcePreset",
    "ForceSource",
    "GainModel",
    "GainModelState",
    "OAuthClient",
    "Patient",
    "ReportVersion",
    "ReviewStatus",
    "Robot",
    "RobotCalibration",
    "RobotKind",
    "Role",
    "Scan",
    "ScanArtifact",
    "ScanEvent",
    "ScanEventKind",
    "ScanState",
    "SessionState",
    "Sex",
    "SubjectKind",
    "User",
]
