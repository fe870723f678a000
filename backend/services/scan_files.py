"""A scan's folder as the database lists it: every file a worker left there, registered as an artifact, and the
result it wrote, read back.

One function serves both ends of a worker: the supervisor calls ``register`` when it sees the worker exit (with
the ``Done`` it sent, whose checksums spare re-reading the files), and the restart reconciliation calls it for a
worker whose backend died before it could (no ``Done``: every file is hashed). A file still named ``.partial``
was recorded up to a crash and is listed as incomplete; the scan job's ``frames/`` directory
(``sonospine.frames/1``) is listed as ``frames`` by its header, complete only if its writer closed it.
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pydantic import ValidationError
from sqlalchemy.orm import Session

from backend.artifacts import ArtifactStore
from backend.services import scans
from controller.scan.report import REPORT_SCHEMA, ScanReport
from controller.worker.artifacts import MEDIA_TYPES, PARTIAL_SUFFIX, RESULT_JSON, sha256_of
from controller.worker.protocol import Done

log = logging.getLogger(__name__)

WORKER_LOG = "worker.log"
FRAMES_DIR, FRAMES_HEADER = "frames", "frames.json"  # the scan job's frames (models.reconstruction.store)


def register(db: Session, store: ArtifactStore, scan_id: int, done: Done | None) -> int:
    """Register (or update) one artifact row per file in the scan's folder, plus ``frames``; returns how many."""
    directory = store.scan_dir(scan_id)
    reported: dict[str, Any] = {a.name: a for a in done.artifacts} if done else {}
    count = 0
    for path in sorted(directory.iterdir()) if directory.exists() else []:
        if not path.is_file() or path.name.startswith("."):
            continue
        name, complete = path.name, True
        if name.endswith(PARTIAL_SUFFIX):  # recorded up to a crash: readable, marked incomplete
            name, complete = name[: -len(PARTIAL_SUFFIX)], False
        info = reported.get(name)
        size = path.stat().st_size
        sha = info.sha256 if info is not None and info.size_bytes == size else sha256_of(path)
        scans.register_artifact(
            db,
            scan_id,
            name=name,
            relpath=store.relpath(path),
            media_type=MEDIA_TYPES.get(name, _media_type(path)),
            size_bytes=size,
            sha256=sha,
            complete=complete,
        )
        count += 1
    return count + _register_frames_dir(db, store, scan_id, directory / FRAMES_DIR / FRAMES_HEADER)


def _register_frames_dir(db: Session, store: ArtifactStore, scan_id: int, header: Path) -> int:
    """The frames directory as one artifact, ``frames``: its header (which the reconstruction reads the chunks
    beside); incomplete when the writer did not close it (a killed worker) or the header cannot be read."""
    if not header.is_file():
        return 0
    try:
        complete = json.loads(header.read_text()).get("complete") is True
    except (OSError, ValueError, AttributeError):
        complete = False
    scans.register_artifact(
        db,
        scan_id,
        name=FRAMES_DIR,
        relpath=store.relpath(header),
        media_type="application/json",
        size_bytes=header.stat().st_size,
        sha256=sha256_of(header),
        complete=complete,
    )
    return 1


def _media_type(path: Path) -> str:
    return {".png": "image/png", ".json": "application/json", ".csv": "text/csv", ".log": "text/plain"}.get(
        path.suffix, "application/octet-stream"
    )


@dataclass(frozen=True)
class LeftResult:
    """What a worker wrote in ``result.json`` before it exited, read without its ``Done`` message.

    ``report``: the document to store as the scan's report (a ``sonospine.report/1`` is validated as a
    ``ScanReport`` first; a test job's own document is kept as it is), None if there is none or it is invalid
    (``problem`` says why). ``stop_reason``: why the job stopped, as it recorded it (None: it ran to its end).
    """

    report: dict[str, Any] | None
    stop_reason: str | None
    problem: str | None = None


def read_left_result(store: ArtifactStore, scan_id: int) -> LeftResult:
    path = store.scan_dir(scan_id) / RESULT_JSON
    if not path.is_file():
        return LeftResult(None, None, f"the worker wrote no {RESULT_JSON}")
    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        return LeftResult(None, None, f"{RESULT_JSON} could not be read: {e}")
    if not isinstance(document, dict):
        return LeftResult(None, None, f"{RESULT_JSON} holds a {type(document).__name__}, not an object")
    reason = document.get("stop_reason")
    stop_reason = reason if isinstance(reason, str) and reason else None
    if document.get("schema") == REPORT_SCHEMA:
        try:
            report = ScanReport.model_validate(document)
        except ValidationError as e:
            log.warning("scan %s: %s is not a valid %s: %s", scan_id, RESULT_JSON, REPORT_SCHEMA, e)
            return LeftResult(None, stop_reason, f"{RESULT_JSON} is not a valid {REPORT_SCHEMA} report")
        return LeftResult(report.to_json(), report.stop_reason)
    return LeftResult(document, stop_reason)
