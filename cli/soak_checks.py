"""What a soak run checks against reality after each scan: files on disk against the artifact rows that name them.

A *lost* artifact is either a row whose file is gone (the console would list something it cannot serve) or a
file in the scan's folder that no row names (a recording the console does not know it has). The scan job's
``frames/`` folder is registered as one row, its header ``frames/frames.json``; the chunks beside it are read in
place, so they count as registered when the header is. Temporaries (``.<name>.tmp-<pid>``) are not recordings.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

FRAMES_HEADER_RELPATH = "frames/frames.json"


@dataclass(frozen=True)
class ArtifactRow:
    scan_id: int
    name: str
    relpath: str  # relative to the artifact store's root


@dataclass(frozen=True)
class LostArtifacts:
    missing_files: tuple[str, ...]  # rows whose file is not on disk (relpaths)
    unregistered_files: tuple[str, ...]  # files in the scan folder no row names (relpaths)

    @property
    def count(self) -> int:
        return len(self.missing_files) + len(self.unregistered_files)


def find_lost_artifacts(store_root: Path, scan_dir: Path, rows: Iterable[ArtifactRow]) -> LostArtifacts:
    """Compare one scan's folder with its artifact rows."""
    registered = {row.relpath for row in rows}
    missing = sorted(r for r in registered if not (store_root / r).is_file())
    scan_rel = scan_dir.resolve().relative_to(store_root.resolve()).as_posix()
    frames_registered = f"{scan_rel}/{FRAMES_HEADER_RELPATH}" in registered
    unregistered = []
    for path in sorted(scan_dir.rglob("*")) if scan_dir.is_dir() else []:
        if not path.is_file() or path.name.startswith("."):
            continue
        relpath = path.resolve().relative_to(store_root.resolve()).as_posix()
        inside = relpath[len(scan_rel) + 1 :]
        if relpath in registered or (frames_registered and inside.startswith("frames/")):
            continue
        unregistered.append(relpath)
    return LostArtifacts(tuple(missing), tuple(unregistered))


def load_artifact_rows(database_url: str, scan_ids: Iterable[int]) -> dict[int, list[ArtifactRow]]:
    """The artifact rows of ``scan_ids``, read from the database itself (not through the API under test)."""
    from sqlalchemy import select

    from backend.db.engine import make_engine
    from backend.db.tables import ScanArtifact

    ids = list(scan_ids)
    rows: dict[int, list[ArtifactRow]] = {i: [] for i in ids}
    engine = make_engine(database_url)
    try:
        with engine.connect() as conn:
            query = select(ScanArtifact.scan_id, ScanArtifact.name, ScanArtifact.relpath)
            for scan_id, name, relpath in conn.execute(query.where(ScanArtifact.scan_id.in_(ids))):
                rows[scan_id].append(ArtifactRow(scan_id, name, relpath))
    finally:
        engine.dispose()
    return rows
