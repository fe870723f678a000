"""Recording a running job into its artifact directory without ever blocking the control loop.

While the job runs, telemetry samples and frames go to ``telemetry.csv.partial`` and ``frames.ssf.partial``
through a writer thread that flushes at least every ``flush_period_s`` and fsyncs at least every
``fsync_period_s`` (so a killed worker loses at most the last second). When the job ends, the files are synced
and renamed to their final names (``os.replace`` is atomic): a finished name is never a half-written file.
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import mimetypes
import os
import queue
import threading
import time
from pathlib import Path
from typing import Any, TextIO

from controller.job import Frame, JobTick
from controller.worker.frames import write_frame
from controller.worker.protocol import ArtifactInfo, finite_or_none

TELEMETRY_CSV = "telemetry.csv"
FRAMES_FILE = "frames.ssf"
RESULT_JSON = "result.json"
PARTIAL_SUFFIX = ".partial"
TELEMETRY_COLUMNS = (
    "time_s",
    "state",
    "force_n",
    "target_force_n",
    "px_m",
    "py_m",
    "pz_m",
)
MEDIA_TYPES = {
    TELEMETRY_CSV: "text/csv",
    FRAMES_FILE: "application/x-sonospine-frames",
    RESULT_JSON: "application/json",
}


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see either the old file or the whole new one."""
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    with tmp.open("wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    fsync_dir(path.parent)


_NOTHING = object()


def _fmt(value: float | None) -> str:
    return "" if value is None or not math.isfinite(value) else repr(float(value))


class ArtifactWriter:
    """Appends ticks and frames from a queue on its own thread; ``finish`` makes the files final."""

    def __init__(self, directory: Path, flush_period_s: float = 0.2, fsync_period_s: float = 1.0) -> None:
        self.directory = directory
        self._flush_period_s, self._fsync_period_s = flush_period_s, fsync_period_s
        self._queue: queue.SimpleQueue[JobTick | Frame | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="artifact-writer", daemon=True)
        self._value_keys: list[str] | None = None
        self._telemetry: TextIO | None = None
        self._frames: Any = None
        self._csv: Any = None
        self.frames_written = 0
        self.samples_written = 0
        self.error: BaseException | None = None

    def start(self) -> None:
        self.directory.mkdir(parents=True, exist_ok=True)
        self._thread.start()

    def record_sample(self, tick: JobTick) -> None:
        self._queue.put(tick)

    def record_frame(self, frame: Frame) -> None:
        self._queue.put(frame)

    # writer thread ----------------------------------------------------------------------------------------------

    def _path(self, name: str) -> Path:
        return self.directory / (name + PARTIAL_SUFFIX)

    def _write_sample(self, tick: JobTick) -> None:
        if self._telemetry is None:
            self._value_keys = sorted(tick.values)
            self._telemetry = self._path(TELEMETRY_CSV).open("w", newline="")
            self._csv = csv.writer(self._telemetry)
            self._csv.writerow([*TELEMETRY_COLUMNS, *self._value_keys])
        if tick.T_world_probe is not None:
            p: Any = tick.T_world_probe[:3, 3]
        else:
            p = tick.p_world_probe_m if tick.p_world_probe_m is not None else (None, None, None)
        row = [repr(tick.time_s), tick.state, _fmt(tick.force_n), _fmt(tick.target_force_n), *map(_fmt, p)]
        row += [_fmt(tick.values.get(k)) for k in self._value_keys or ()]
        self._csv.writerow(row)
        self.samples_written += 1

    def _write_frame(self, frame: Frame) -> None:
        if self._frames is None:
            self._frames = self._path(FRAMES_FILE).open("wb")
        write_frame(self._frames, frame)
        self.frames_written += 1

    def _files(self) -> list[Any]:
        return [f for f in (self._telemetry, self._frames) if f is not None]

    def _run(self) -> None:
        last_flush = last_fsync = time.monotonic()
        try:
            while True:
                try:
                    item: JobTick | Frame | object | None = self._queue.get(timeout=self._flush_period_s)
                except queue.Empty:
                    item = _NOTHING  # nothing new: still flush and fsync on time
                if item is None:
                    break
                if isinstance(item, JobTick):
                    self._write_sample(item)
                elif isinstance(item, Frame):
                    self._write_frame(item)
                now = time.monotonic()
                if now - last_flush >= self._flush_period_s or self._queue.empty():
                    for f in self._files():
                        f.flush()
                    last_flush = now
                if now - last_fsync >= self._fsync_period_s:
                    for f in self._files():
                        os.fsync(f.fileno())
                    last_fsync = now
        except BaseException as e:  # disk full, permissions: report at finish, never crash the control loop
            self.error = e
        finally:
            for f in self._files():
                f.flush()
                os.fsync(f.fileno())
                f.close()

    # end of the job ---------------------------------------------------------------------------------------------

    def close(self, timeout_s: float = 30.0) -> None:
        """Drain the queue and close the files, leaving them ``.partial``."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join(timeout_s)

    def finish(self, result: dict[str, Any], timeout_s: float = 30.0) -> list[ArtifactInfo]:
        """Close, rename the recordings to their final names, write ``result.json``; describe every file."""
        self.close(timeout_s)
        infos = []
        for name in (TELEMETRY_CSV, FRAMES_FILE):
            partial = self._path(name)
            if partial.exists():
                os.replace(partial, self.directory / name)
        write_atomic(
            self.directory / RESULT_JSON, json.dumps(finite_or_none(result), indent=1, allow_nan=False).encode()
        )
        fsync_dir(self.directory)
        for name in (TELEMETRY_CSV, FRAMES_FILE, RESULT_JSON):
            path = self.directory / name
            if path.exists():
                infos.append(ArtifactInfo(name, MEDIA_TYPES[name], path.stat().st_size, sha256_of(path)))
        # Files a job wrote into the folder itself (the scan's coronal image, curvature, force plot); folders, such
        # as the scan's frames directory, stay on disk beside them and are read in place.
        for path in sorted(self.directory.iterdir()):
            if path.is_file() and path.name not in MEDIA_TYPES and not path.name.endswith(PARTIAL_SUFFIX):
                media = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
                infos.append(ArtifactInfo(path.name, media, path.stat().st_size, sha256_of(path)))
        return infos
