"""Typed settings from ``SONOSPINE_*`` environment variables, an optional TOML file and defaults.

Precedence (highest first): values passed to ``Settings(...)``, environment variables, the TOML file named by
``SONOSPINE_SETTINGS_FILE``, defaults. Nested groups use ``__`` in environment names, e.g.
``SONOSPINE_WORKER__HEARTBEAT_S=0.05``.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import Any

import platformdirs
from pydantic import BaseModel, Field, SecretStr, field_validator
from pydantic_settings import (
    BaseSettings,
    PydanticBaseSettingsSource,
    SettingsConfigDict,
    TomlConfigSettingsSource,
)

# The safety layer's hard limit on the pressing force (controller.safety.config; a test keeps the two equal).
# Settings may lower it, never raise it.
HARD_FORCE_CEILING_N = 30.0

SETTINGS_FILE_ENV = "SONOSPINE_SETTINGS_FILE"


class WorkerSettings(BaseModel):
    """How the backend runs and watches control workers (one process per active scan)."""

    heartbeat_s: float = Field(0.05, gt=0, le=0.1, description="period of the backend's heartbeat to the worker")
    backend_silence_s: float = Field(
        0.2, gt=0, le=0.2, description="the worker stops its job by itself after this long without a message"
    )
    worker_timeout_s: float = Field(
        2.0, gt=0, le=30, description="a worker silent this long is killed and its scan aborted"
    )
    startup_timeout_s: float = Field(
        30.0, gt=0, le=300, description="time a new worker gets to start (imports, job set-up) before it is killed"
    )
    stop_grace_s: float = Field(
        15.0, gt=0, le=120, description="time a stopping worker gets to retract before it is killed"
    )
    telemetry_hz: float = Field(100.0, ge=50, le=1000, description="telemetry publishing and recording rate")
    realtime: bool = Field(True, description="pace the control job at its own dt (off: as fast as it can run)")
    scan_job: str = Field(
        "scan", description="control job a scan runs (see controller.worker.jobs; 'scan' needs job_params.phantom_dir)"
    )
    job_params: dict[str, Any] = Field(
        default_factory=dict, description="extra parameters for every scan job (e.g. the test job's ticks)"
    )
    python: str | None = Field(None, description="interpreter for workers (default: the one running the backend)")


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
        HARD_FORCE_CEILING_N, gt=0, le=HARD_FORCE_CEILING_N, description="highest pressing force any scan may use"
    )
    worker: WorkerSettings = Field(default_factory=WorkerSettings)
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


def load_settings(**overrides: Any) -> Settings:
    return Settings(**overrides)
