"""Typed settings from ``SONOSPINE_*`` environment variables, an optional TOML file and defaults.

Precedence (highest first): values passed to ``Settings(...)``, environment variables, the TOML file named by
``SONOSPINE_SETTINGS_FILE``, defaults. Nested groups use ``__`` in environment names, e.g.
``SONOSPINE_WORKER__HEARTBEAT_S=0.05``.
"""

from __future__ import annotations

import ipaddress
import os
import secrets
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import platformdirs
from pydantic import BaseModel, Field, SecretStr, field_validator
from pydantic_settings import (
    BaseSettings,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    TomlConfigSettingsSource,
)

from controller.limits import SCAN_FORCE_N

# The safety layer's hard limit on the pressing force (controller.safety.config; a test keeps the two equal).
# No scan comes near it: scan and preset forces lie in controller.limits.SCAN_FORCE_N (2–20 N), and the
# configurable ceiling below may only lower that range's top.
HARD_FORCE_CEILING_N = 30.0

IpNetwork = ipaddress.IPv4Network | ipaddress.IPv6Network
# RFC 1918 and IPv6 unique-local: where a hospital puts the controller boxes of its arms.
DEFAULT_XARM_NETWORKS = ("10.0.0.0/8", "172.16.0.0/12", "192.168.0.0/16", "fc00::/7")

SETTINGS_FILE_ENV = "SONOSPINE_SETTINGS_FILE"


class WorkerSettings(BaseModel):
    """How the backend runs and watches control workers (one process per active scan)."""

    heartbeat_s: float = Field(0.05, gt=0, le=0.1, description="period of the backend's heartbeat to the worker")
    backend_silence_s: float = Field(
        0.2, gt=0, le=0.2, description="the worker stops its job by itself after this long without a message"
    )
    backend_patience_s: float = Field(
        2.0,
        gt=0,
        le=10,
        description="the worker's pulse process keeps its heartbeat going through a stall of the backend this long "
        "(a busy machine); a backend frozen longer counts as dead: the beats stop and the worker stops 200 ms later",
    )
    worker_timeout_s: float = Field(
        2.0, gt=0, le=30, description="a worker silent this long is killed and its scan aborted"
    )
    stall_timeout_s: float = Field(
        30.0,
        gt=0,
        le=600,
        description="a worker that beats but whose control loop makes no tick this long is hung: killed, scan aborted "
        "(a loop that merely crawls on a busy machine slows the scan down and is never killed for it)",
    )
    startup_timeout_s: float = Field(
        30.0, gt=0, le=300, description="time a new worker gets to start (imports, job set-up) before it is killed"
    )
    cold_start_allowance_s: float = Field(
        120.0,
        ge=0,
        le=600,
        description="extra start-up time a worker gets while numba's cache of the control kernels is not built (an "
        "install that skipped `python -m controller.warmup`: the worker compiles them, ~50 s on a busy 2-core machine)",
    )
    stop_grace_s: float = Field(
        15.0, gt=0, le=120, description="time a stopping worker gets to retract, on its own clock, before it is killed"
    )
    leftover_wait_s: float = Field(
        25.0,
        gt=0,
        le=600,
        description="after a restart, how long a worker left by the dead backend may keep its robot (it stops within "
        "backend_patience_s of the silence, then retracts within stop_grace_s) before it is killed",
    )
    reconcile_period_s: float = Field(
        2.0, gt=0, le=300, description="how often active scans are checked against the workers that really run"
    )
    telemetry_hz: float = Field(100.0, ge=50, le=1000, description="telemetry publishing and recording rate")
    realtime: bool = Field(True, description="pace the control job at its own dt (off: as fast as it can run)")
    rt_priority: int = Field(
        10,
        ge=0,
        le=49,
        description="SCHED_FIFO priority of a hardware robot's paced control loop where the OS permits it (0: the "
        "normal class; simulated robots always run in it); see controller/worker/scheduling.py",
    )
    scan_job: str = Field(
        "scan", description="control job a scan runs (see controller.worker.jobs; 'scan' needs job_params.phantom_dir)"
    )
    job_params: dict[str, Any] = Field(
        default_factory=dict, description="extra parameters for every scan job (e.g. the test job's ticks)"
    )
    python: str | None = Field(None, description="interpreter for workers (default: the one running the backend)")


class FhirSettings(BaseModel):
    """How FHIR resources name the hospital's identifiers and SonoSpine's own codes (``SONOSPINE_FHIR__*``)."""

    mrn_system: str = Field(
        "urn:sonospine:mrn",
        min_length=1,
        max_length=255,
        description="Identifier.system of the patient's MRN: set it to the hospital's own (e.g. its OID as urn:oid:…)",
    )
    code_system: str = Field(
        "urn:sonospine:codesystem:measurement",
        min_length=1,
        max_length=255,
        description="system of the measurements no standard code names (the spinous-process angle, the Cobb "
        "interval); served as a CodeSystem resource",
    )


class AuthSettings(BaseModel):
    """Sign-in sessions, machine clients, throttling and the password policy (see docs/security.md)."""

    session_idle_s: int = Field(
        1800, ge=60, le=86_400, description="a refresh token unused this long expires (sign in again)"
    )
    session_max_s: int = Field(
        43_200, ge=300, le=7 * 86_400, description="a sign-in session ends this long after the password was given"
    )
    client_token_ttl_s: int = Field(900, ge=60, le=3600, description="lifetime of a machine client's access token")
    client_secret_grace_s: int = Field(
        86_400, ge=0, le=30 * 86_400, description="after a rotation the previous client secret works this long"
    )
    ws_ticket_ttl_s: int = Field(30, ge=5, le=300, description="a WebSocket ticket must be used within this time")
    login_attempts_per_source: int = Field(
        30, ge=1, le=10_000, description="sign-in attempts one address may make per source_window_s"
    )
    source_window_s: int = Field(60, ge=1, le=3600)
    login_failures_per_account: int = Field(
        5, ge=1, le=100, description="failed sign-ins on one user name per account_window_s before it is throttled"
    )
    account_window_s: int = Field(300, ge=1, le=86_400)
    lockout_after_failures: int = Field(
        10, ge=3, le=1000, description="consecutive failed sign-ins that lock an account until an admin unlocks it"
    )
    hash_concurrency: int = Field(
        1, ge=1, le=8, description="password hashes computed at once (argon2 takes ~64 MiB and a core each)"
    )
    hash_queue: int = Field(
        8, ge=0, le=256, description="password checks that may wait for a hashing slot; more are refused (429)"
    )
    password_min_length: int = Field(12, ge=8, le=64)
    password_min_score: int = Field(3, ge=2, le=4, description="zxcvbn strength score a new password needs (0–4)")


class DicomSettings(BaseModel):
    """What the DICOM exports say about where they come from, and the UIDs they are named under."""

    uid_root: str = Field(
        "2.25",
        pattern=r"^[0-2](\.(0|[1-9][0-9]*))*$",
        max_length=40,
        description="organisation UID root (e.g. 1.2.826.0.1.3680043.10.1234); 2.25: UUID-derived UIDs (PS3.5 B.2)",
    )
    institution_name: str = Field("", max_length=64, description="Institution Name (0008,0080) of every object")
    institution_department: str = Field("", max_length=64, description="Institutional Department Name")
    station_name: str = Field("SONOSPINE", max_length=16, description="Station Name (0008,1010)")
    sweep_frame_step: int = Field(
        4, ge=1, le=100, description="every Nth tracked frame goes into the sweep object (Enhanced US Volume)"
    )
    sweep_pixel_block: int = Field(
        4, ge=1, le=8, description="the sweep's frames averaged over N × N pixel blocks (4: 160 × 120, 0.5 mm)"
    )


class ArchiveSettings(BaseModel):
    """The hospital's archive: DICOMweb for storing and reading, DIMSE C-FIND for its modality worklist."""

    dicomweb_url: str | None = Field(None, description="DICOMweb base URL (STOW/QIDO/WADO), e.g. http://pacs/dicom-web")
    username: str | None = Field(None, description="HTTP basic user for the DICOMweb service, if it needs one")
    password: SecretStr | None = None
    timeout_s: float = Field(30.0, gt=0, le=600, description="one DICOMweb request")
    retry_base_s: float = Field(5.0, gt=0, le=3600, description="first wait before a failed export is retried")
    retry_max_s: float = Field(900.0, gt=0, le=86_400, description="longest wait between retries")
    max_attempts: int = Field(12, ge=1, le=1000, description="an export is marked failed after this many attempts")
    poll_s: float = Field(2.0, gt=0, le=600, description="how often the background sender looks for due exports")
    worklist_host: str | None = Field(None, description="host of the archive's Modality Worklist SCP (C-FIND)")
    worklist_port: int = Field(4242, ge=1, le=65535)
    worklist_aet: str = Field("ORTHANC", min_length=1, max_length=16, description="called AE title of the worklist")
    calling_aet: str = Field("SONOSPINE", min_length=1, max_length=16, description="this console's AE title")
    modality: str = Field("US", max_length=16, description="modality the worklist query asks for")


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="SONOSPINE_", env_nested_delimiter="__", extra="ignore")

    data_dir: Path = Field(default_factory=lambda: platformdirs.user_data_path("sonospine"))
    database_url: str | None = Field(None, description="SQLAlchemy URL; default: SQLite in data_dir")
    artifact_dir: Path | None = Field(None, description="artifact store root; default: data_dir/artifacts")
    secret_key: SecretStr | None = Field(None, description="token signing key; default: generated in data_dir")
    token_ttl_s: int = Field(900, ge=60, le=86_400, description="lifetime of an access token")
    setup_token: SecretStr | None = Field(
        None, description="one-time token for creating the first admin; default: random, printed at start"
    )
    threadpool_size: int = Field(
        8, ge=1, le=200, description="threads serving request handlers (they are CPU-bound; more only contend)"
    )
    force_ceiling_n: float = Field(
        SCAN_FORCE_N.high,
        ge=SCAN_FORCE_N.low,
        le=SCAN_FORCE_N.high,
        description=f"highest pressing force any scan may use; may lower, never raise, {SCAN_FORCE_N.describe()}",
    )
    wal_checkpoint_period_s: float = Field(
        300.0,
        gt=0,
        le=86_400,
        description="SQLite in WAL mode: how often the write-ahead log is checkpointed and emptied (and at shutdown)",
    )
    storage_reserve_mb: int = Field(
        1024,
        ge=0,
        le=1_000_000,
        description="free space the data folder must have before a scan starts (a scan records hundreds of MB)",
    )
    public_url: str = Field(
        "http://127.0.0.1:8000",
        description="the address people and hospital systems reach the console at; links in exports use it",
    )
    xarm_networks: list[IpNetwork] = Field(
        default_factory=lambda: [ipaddress.ip_network(n) for n in DEFAULT_XARM_NETWORKS],
        description="private networks an xArm controller's address must lie in",
    )
    auth: AuthSettings = Field(default_factory=AuthSettings)
    worker: WorkerSettings = Field(default_factory=WorkerSettings)
    fhir: FhirSettings = Field(default_factory=FhirSettings)

    @field_validator("public_url")
    @classmethod
    def _absolute_url(cls, url: str) -> str:
        parts = urlsplit(url)
        if parts.scheme not in ("http", "https") or not parts.netloc or parts.query or parts.fragment:
            raise ValueError(
                f"public_url={url!r}: give the console's absolute http(s) address without query or fragment, "
                "e.g. https://sonospine.hospital.example"
            )
        return url.rstrip("/")

    @field_validator("xarm_networks")
    @classmethod
    def _private_networks(cls, networks: list[IpNetwork]) -> list[IpNetwork]:
        for net in networks:
            if not net.is_private or net.is_link_local or net.is_loopback or net.is_multicast or net.is_unspecified:
                raise ValueError(
                    f"xarm_networks: {net} is not a private range a robot can be in; allowed: subnets of "
                    f"{', '.join(DEFAULT_XARM_NETWORKS)} (never link-local 169.254.0.0/16, loopback or multicast)"
                )
            overlap = [r for r in ("169.254.0.0/16", "fe80::/10") if _overlaps(net, ipaddress.ip_network(r))]
            if overlap:
                raise ValueError(f"xarm_networks: {net} overlaps the link-local range {overlap[0]}")
        return networks

    dicom: DicomSettings = Field(default_factory=DicomSettings)
    archive: ArchiveSettings = Field(default_factory=ArchiveSettings)

    @field_validator("database_url")
    @classmethod
    def _known_dialect(cls, url: str | None) -> str | None:
        if url is not None and not url.startswith(("sqlite", "postgresql")):
            raise ValueError(f"database_url={url!r}: only sqlite:/// and postgresql+psycopg:// URLs are supported")
        return url

    @classmethod
    def settings_customise_sources(
        cls,
        settings_cls: type[BaseSettings],
        init_settings: PydanticBaseSettingsSource,
        env_settings: PydanticBaseSettingsSource,
        dotenv_settings: PydanticBaseSettingsSource,
        file_secret_settings: PydanticBaseSettingsSource,
    ) -> tuple[PydanticBaseSettingsSource, ...]:
        sources: list[PydanticBaseSettingsSource] = [init_settings, env_settings]
        file = os.environ.get(SETTINGS_FILE_ENV)
        if file:
            if not Path(file).is_file():
                raise FileNotFoundError(f"{SETTINGS_FILE_ENV}={file!r} does not name a readable TOML file")
            sources.append(TomlConfigSettingsSource(settings_cls, toml_file=Path(file)))
        return tuple(sources)

    # Derived values -----------------------------------------------------------------------------------------

    @property
    def resolved_database_url(self) -> str:
        return self.database_url or f"sqlite:///{self.data_dir / 'sonospine.db'}"

    @property
    def resolved_artifact_dir(self) -> Path:
        return self.artifact_dir or self.data_dir / "artifacts"

    def signing_key(self) -> str:
        """The token key: from the settings, else a random key kept in ``data_dir`` (0600) across restarts."""
        if self.secret_key is not None:
            return self.secret_key.get_secret_value()
        path = self.data_dir / "secret_key"
        if not path.exists():
            self.data_dir.mkdir(parents=True, exist_ok=True)
            try:
                fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            except FileExistsError:  # another process made it first; use theirs
                pass
            else:
                with os.fdopen(fd, "w") as f:
                    f.write(secrets.token_urlsafe(48))
        return path.read_text().strip()


def _overlaps(a: IpNetwork, b: IpNetwork) -> bool:
    return a.version == b.version and a.overlaps(b)
