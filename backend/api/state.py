"""The resources an app instance holds for its lifetime (created in its lifespan, reached through deps)."""

from __future__ import annotations

import secrets
from dataclasses import dataclass, field

from sqlalchemy import Engine
from sqlalchemy.orm import Session, sessionmaker

from backend.archive.exports import ExportSender
from backend.artifacts import ArtifactStore
from backend.services.audit_sink import AuditSink
from backend.services.gain_models import GainFitter
from backend.services.housekeeping import Housekeeper
from backend.services.login_throttle import LoginThrottle
from backend.services.password_hashing import HashingPool
from backend.services.password_policy import PasswordPolicy
from backend.services.principals import PrincipalCache
from backend.services.reconcile import Reconciler
from backend.services.supervisor import Supervisor
from backend.services.telemetry import TelemetryHub
from backend.services.ws_tickets import TicketBook
from backend.settings import Settings


@dataclass
class AppState:
    settings: Settings
    engine: Engine
    sessions: sessionmaker[Session]
    store: ArtifactStore
    hub: TelemetryHub
    supervisor: Supervisor
    fitter: GainFitter
    audit_sink: AuditSink
    principals: PrincipalCache
    signing_key: str
    throttle: LoginThrottle
    hasher: HashingPool
    tickets: TicketBook
    password_policy: PasswordPolicy
    export_sender: ExportSender
    reconciler: Reconciler
    housekeeper: Housekeeper
    setup_token: str = field(default_factory=lambda: secrets.token_urlsafe(16))
