"""The data folder's health: writable, and with room for a scan before the scan starts.

A scan records hundreds of megabytes (frames, telemetry, the volume). A data folder that cannot be written
(a read-only mount, wrong permissions) is said at start-up in one sentence, not a traceback; a disk with less
than the reserve free refuses new scans before they start, so a scan never runs out of disk with the probe on a
patient, and the database always has room for the records of what is running.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from backend.errors import BackendError

MB = 1024 * 1024


class StorageError(BackendError):
    """The data folder cannot take what it must (not writable, or below its reserve of free space)."""

    status_code = 507
    code = "insufficient_storage"


def check_writable(folder: Path, what: str) -> None:
    """Create ``folder`` if needed and write, sync and remove a probe file in it; ``StorageError`` if it can't."""
    probe = folder / ".sonospine-write-check"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        try:
            os.write(fd, b"ok")
            os.fsync(fd)
        finally:
            os.close(fd)
        probe.unlink()
    except OSError as e:
        raise StorageError(
            f"the {what} {folder} cannot be written ({e.strerror or e}); point SONOSPINE_DATA_DIR (or the setting "
            "for it) at a writable folder, or fix the folder's mount or permissions"
        ) from None


def check_free_space(folder: Path, reserve_mb: int, what: str) -> None:
    """``StorageError`` if the file system of ``folder`` has less than ``reserve_mb`` free."""
    try:
        free = shutil.disk_usage(folder).free
    except OSError as e:
        raise StorageError(f"the {what} {folder} cannot be read ({e.strerror or e})") from None
    if free < reserve_mb * MB:
        raise StorageError(
            f"only {free / MB:.0f} MB free for the {what} {folder}; a scan needs the reserve of {reserve_mb} MB "
            "(setting storage_reserve_mb) free before it starts: free some space or move the data folder"
        )
