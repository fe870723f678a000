"""The artifact store: large files (frames, telemetry, images, gains, demonstrations) on disk, named by the DB.

Files are written atomically (temporary name in the same directory, fsync, ``os.replace``, fsync of the
directory) *before* the row that names them is committed, so a committed row never points at a half-written
file. Leftover temporaries from a crash are named ``.<name>.tmp-<pid>`` and removed by ``sweep_temporaries``.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

from backend.errors import NotFound
from controller.worker.artifacts import sha256_of, write_atomic


@dataclass(frozen=True)
class StoredFile:
    relpath: str  # relative to the store root, '/'-separated
    size_bytes: int
    sha256: str


class ArtifactStore:
    def __init__(self, root: Path) -> None:
        self.root = root.resolve()

    def ensure(self) -> None:
        self.root.mkdir(parents=True, exist_ok=True)

    def path(self, relpath: str) -> Path:
        """The absolute path of ``relpath``; refuses anything that would leave the store."""
        path = (self.root / relpath).resolve()
        if not path.is_relative_to(self.root):
            raise NotFound("artifact", relpath)
        return path

    def relpath(self, path: Path) -> str:
        return path.resolve().relative_to(self.root).as_posix()

    def scan_dir(self, scan_id: int) -> Path:
        return self.root / "scans" / str(scan_id)

    def put(self, relpath: str, data: bytes) -> StoredFile:
        path = self.path(relpath)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, data)
        return StoredFile(relpath, len(data), hashlib.sha256(data).hexdigest())

    def describe(self, relpath: str) -> StoredFile:
        path = self.path(relpath)
        return StoredFile(relpath, path.stat().st_size, sha256_of(path))

    def read(self, relpath: str) -> bytes:
        path = self.path(relpath)
        if not path.is_file():
            raise NotFound("artifact file", relpath)
        return path.read_bytes()

    def sweep_temporaries(self) -> int:
        """Remove temporaries left by a crash mid-write; returns how many."""
        removed = 0
        if not self.root.exists():
            return 0
        for tmp in self.root.rglob(".*.tmp-*"):
            tmp.unlink(missing_ok=True)
            removed += 1
        return removed


__all__ = ["ArtifactStore", "StoredFile"]
