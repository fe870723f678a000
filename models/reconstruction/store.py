"""The frames directory, format ``sonospine.frames/1``: appendable during a scan, read back for reconstruction.

Layout::

    FRAMES_DIR/
      frames.json            header, written when the directory is created, rewritten (atomically) on close
      chunk-000000.npz       frames 0 .. k-1     (uncompressed .npz; one file per chunk)
      chunk-000001.npz       frames k .. 2k-1
      ...

``frames.json``::

    {"schema": "sonospine.frames/1",
     "image": {"height_px": 480, "width_px": 640, "pixel_mm": 0.125, "dtype": "uint8"},
     "pose": "T_patient_probe, (4, 4), metres, patient frame P (x right, y cranial, z posterior)",
     "chunk_max_frames": 10, "chunk_max_age_s": 1.0,
     "complete": false,                 # true once the writer was closed
     "frames": null, "chunks": null,    # set on close
     "meta": {...}}                     # free-form, from the writer (scan id, phantom, ...)

Every chunk holds the columns of :class:`models.reconstruction.frames.FrameBatch` as arrays of the same length n:
``images`` (n, H, W) uint8, ``T_patient_probe`` (n, 4, 4) float64 [m], ``time_s`` (n,) float64 [s],
``force_n`` (n,) float64 [N], ``det_ran``/``det_present`` (n,) bool, ``det_confidence``/``det_x_px``/
``det_y_px``/``det_lateral_mm`` (n,) float32 (NaN where the detector did not run), plus ``first_index`` ().

**Crash safety.** A chunk is written to ``.chunk-NNNNNN.npz.tmp``, fsynced and renamed (atomic), so a chunk file
that exists is complete. The writer closes a chunk when it holds ``chunk_max_frames`` frames or its first frame
is ``chunk_max_age_s`` older than the newest (10 frames / 1 s at the paper's 10 frames/s), so a crash loses at most
the last second. Readers take every ``chunk-*.npz`` in order and ignore temporaries; a header with
``complete: false`` just means the scan did not end cleanly. No compression: reading back must be fast (the
reconstruction has 5 s after the end of a ~1 GB scan).
"""

from __future__ import annotations

import json
import os
import queue
import re
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from models.reconstruction.errors import FramesFormatError
from models.reconstruction.frames import _COLUMNS, FrameBatch, TrackedFrame, check_frame
from models.ultrasound.geometry import ProbeGeometry

FRAMES_SCHEMA = "sonospine.frames/1"
HEADER_FILE = "frames.json"
_CHUNK_RE = re.compile(r"^chunk-(\d{6})\.npz$")


def _fsync_dir(directory: Path) -> None:
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic(path: Path, write: Any, fsync: bool) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with tmp.open("wb") as f:
        write(f)
        f.flush()
        if fsync:
            os.fsync(f.fileno())
    os.replace(tmp, path)
    if fsync:
        _fsync_dir(path.parent)


class FramesWriter:
    """Append tracked frames to a new frames directory (see the module docstring for the format).

    ``append`` validates and buffers the frame (a copy of the image) and writes a chunk when one is due; with
    ``background=True`` the chunk files are written by a thread so ``append`` never waits for the disk (a write
    error is raised by the next ``append``/``close``). Use as a context manager or call ``close()``; closing
    writes the last partial chunk and marks the header ``complete``. Not thread-safe: one producer.
    """

    def __init__(
        self,
        directory: Path,
        *,
        geometry: ProbeGeometry | None = None,
        chunk_max_frames: int = 10,
        chunk_max_age_s: float = 1.0,
        background: bool = False,
        fsync: bool = True,
        meta: dict[str, Any] | None = None,
    ) -> None:
        if chunk_max_frames < 1:
            raise ValueError(f"chunk_max_frames={chunk_max_frames}; must be >= 1")
        if not chunk_max_age_s > 0.0:
            raise ValueError(f"chunk_max_age_s={chunk_max_age_s}; must be > 0")
        self.directory = Path(directory)
        self.geometry = geometry or ProbeGeometry()
        self.chunk_max_frames = chunk_max_frames
        self.chunk_max_age_s = chunk_max_age_s
        self._fsync = fsync
        self._meta = dict(meta or {})
        self._created_unix_s = round(time.time(), 3)
        self._buffer: list[TrackedFrame] = []
        self._chunks = 0
        self._frames = 0
        self._closed = False
        self._error: BaseException | None = None
        self.directory.mkdir(parents=True, exist_ok=True)
        if (self.directory / HEADER_FILE).exists() or any(self.directory.glob("chunk-*.npz")):
            raise FramesFormatError(f"{self.directory} already holds frames; a frames directory is written once")
        self._write_header(complete=False)
        self._queue: queue.Queue[tuple[int, FrameBatch, int] | None] | None = None
        self._thread: threading.Thread | None = None
        if background:
            self._queue = queue.Queue(maxsize=64)
            self._thread = threading.Thread(target=self._drain, name="frames-writer", daemon=True)
            self._thread.start()

    # --------------------------------------------------------------------------------------------- public
    @property
    def frames_written(self) -> int:
        """Frames accepted so far (buffered or on disk)."""
        return self._frames

    def append(self, frame: TrackedFrame) -> None:
        """Validate and buffer one frame; writes a chunk when ``chunk_max_frames`` or ``chunk_max_age_s`` is reached."""
        self._raise_pending()
        if self._closed:
            raise FramesFormatError(f"frames writer for {self.directory} is closed")
        check_frame(frame, self.geometry)
        frame = TrackedFrame(
            np.array(frame.image, dtype=np.uint8, copy=True),
            np.array(frame.T_patient_probe, float),
            float(frame.time_s),
            float(frame.force_n),
            frame.detection,
        )
        self._buffer.append(frame)
        self._frames += 1
        age_s = frame.time_s - self._buffer[0].time_s
        if len(self._buffer) >= self.chunk_max_frames or age_s >= self.chunk_max_age_s:
            self.flush()

    def flush(self) -> None:
        """Write the buffered frames as one chunk now (no-op when nothing is buffered)."""
        if not self._buffer:
            return
        batch = FrameBatch.from_frames(self._buffer)
        first = self._frames - len(self._buffer)
        self._buffer = []
        job = (self._chunks, batch, first)
        self._chunks += 1
        if self._queue is not None:
            self._queue.put(job)
        else:
            self._write_chunk(*job)

    def close(self) -> None:
        """Write what is buffered, wait for the writer thread, and mark the header complete."""
        if self._closed:
            return
        self.flush()
        self._closed = True
        if self._queue is not None and self._thread is not None:
            self._queue.put(None)
            self._thread.join()
        self._raise_pending()
        self._write_header(complete=True)

    def __enter__(self) -> FramesWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --------------------------------------------------------------------------------------------- internals
    def _raise_pending(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise FramesFormatError(f"writing frames to {self.directory} failed: {error}") from error

    def _drain(self) -> None:
        assert self._queue is not None
        while True:
            job = self._queue.get()
            if job is None:
                return
            try:
                self._write_chunk(*job)
            except BaseException as exc:  # reported to the producer on its next call
                self._error = exc

    def _write_chunk(self, index: int, batch: FrameBatch, first_index: int) -> None:
        arrays = {name: getattr(batch, name) for name in _COLUMNS}
        arrays["first_index"] = np.array(first_index, dtype=np.int64)
        _write_atomic(self.directory / f"chunk-{index:06d}.npz", lambda f: np.savez(f, **arrays), self._fsync)

    def _write_header(self, complete: bool) -> None:
        g = self.geometry
        header = {
            "schema": FRAMES_SCHEMA,
            "image": {"height_px": g.height_px, "width_px": g.width_px, "pixel_mm": g.pixel_mm, "dtype": "uint8"},
            "pose": "T_patient_probe, (4, 4), metres, patient frame P (x right, y cranial, z posterior)",
            "chunk_max_frames": self.chunk_max_frames,
            "chunk_max_age_s": self.chunk_max_age_s,
            "complete": complete,
            "frames": self._frames if complete else None,
            "chunks": self._chunks if complete else None,
            "created_unix_s": self._created_unix_s,
            "meta": self._meta,
        }
        data = (json.dumps(header, indent=2) + "\n").encode()
        _write_atomic(self.directory / HEADER_FILE, lambda f: f.write(data), self._fsync)


@dataclass(frozen=True)
class FramesHeader:
    geometry: ProbeGeometry
    complete: bool
    frames: int | None
    chunks: int | None
    meta: dict[str, Any]


class FramesReader:
    """Read a frames directory back: ``header``, ``chunks()`` (one :class:`FrameBatch` per chunk file), ``read()``
    (everything), ``tracking()`` (poses, forces and detections, no images: cheap)."""

    def __init__(self, directory: Path) -> None:
        self.directory = Path(directory)
        self.header = _read_header(self.directory)
        self.chunk_paths = self._chunk_paths()
        if self.header.complete and self.header.chunks is not None and self.header.chunks != len(self.chunk_paths):
            raise FramesFormatError(
                f"{self.directory / HEADER_FILE} says {self.header.chunks} chunks but {len(self.chunk_paths)} "
                "chunk files are there; the directory is incomplete"
            )

    def _chunk_paths(self) -> list[Path]:
        found = sorted((int(m.group(1)), p) for p in self.directory.iterdir() if (m := _CHUNK_RE.match(p.name)))
        for expected, (index, path) in enumerate(found):
            if index != expected:
                raise FramesFormatError(f"{self.directory}: chunk {expected:06d} is missing (next is {path.name})")
        return [p for _, p in found]

    def __len__(self) -> int:
        return len(self.chunk_paths)

    def chunk(self, i: int, images: bool = True) -> FrameBatch:
        path = self.chunk_paths[i]
        g = self.header.geometry
        try:
            with np.load(path) as npz:
                missing = [name for name in _COLUMNS if name not in npz.files]
                if missing:
                    raise FramesFormatError(f"{path}: missing array(s) {missing}; format {FRAMES_SCHEMA}")
                columns = {name: npz[name] for name in _COLUMNS if images or name != "images"}
        except (OSError, ValueError) as exc:
            raise FramesFormatError(f"{path} is not a readable .npz chunk: {exc}") from None
        n = len(columns["time_s"])
        if images:
            shape = columns["images"].shape
            if columns["images"].dtype != np.uint8 or shape != (n, g.height_px, g.width_px):
                raise FramesFormatError(
                    f"{path}: 'images' is {columns['images'].dtype} {shape}; expected uint8 "
                    f"({n}, {g.height_px}, {g.width_px})"
                )
        else:
            columns["images"] = np.zeros((n, 0, 0), np.uint8)
        if columns["T_patient_probe"].shape != (n, 4, 4):
            raise FramesFormatError(
                f"{path}: 'T_patient_probe' is {columns['T_patient_probe'].shape}; expected ({n}, 4, 4)"
            )
        for name in _COLUMNS[2:]:
            if columns[name].shape != (n,):
                raise FramesFormatError(f"{path}: '{name}' has shape {columns[name].shape}; expected ({n},)")
        return FrameBatch(**columns)

    def chunks(self, images: bool = True) -> Iterator[FrameBatch]:
        for i in range(len(self.chunk_paths)):
            yield self.chunk(i, images)

    def read(self) -> FrameBatch:
        return FrameBatch.concatenate(list(self.chunks()))

    def tracking(self) -> FrameBatch:
        """Every frame without its image (poses, times, forces, detections)."""
        return FrameBatch.concatenate(list(self.chunks(images=False)))


def _read_header(directory: Path) -> FramesHeader:
    path = directory / HEADER_FILE
    if not path.is_file():
        raise FramesFormatError(f"{directory} is not a frames directory: {HEADER_FILE} is missing")
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise FramesFormatError(f"{path} is not valid JSON: {exc}") from None
    if not isinstance(doc, dict) or doc.get("schema") != FRAMES_SCHEMA:
        got = doc.get("schema") if isinstance(doc, dict) else type(doc).__name__
        raise FramesFormatError(f"{path}: 'schema' is {got!r}; allowed: {FRAMES_SCHEMA!r}")
    image = doc.get("image")
    if not isinstance(image, dict):
        raise FramesFormatError(f"{path}: 'image' must be an object with width_px, height_px and pixel_mm")
    try:
        geometry = ProbeGeometry(
            width_px=int(image["width_px"]), height_px=int(image["height_px"]), pixel_mm=float(image["pixel_mm"])
        )
    except (TypeError, KeyError, ValueError):
        raise FramesFormatError(f"{path}: 'image' must hold width_px, height_px and pixel_mm; got {image!r}") from None
    return FramesHeader(
        geometry=geometry,
        complete=bool(doc.get("complete", False)),
        frames=doc.get("frames"),
        chunks=doc.get("chunks"),
        meta=dict(doc.get("meta") or {}),
    )


def write_frames(directory: Path, batch: FrameBatch, *, chunk_max_frames: int = 100, **kwargs: Any) -> Path:
    """Write a whole batch as a frames directory (tests, simulated sweeps); returns ``directory``."""
    with FramesWriter(directory, chunk_max_frames=chunk_max_frames, chunk_max_age_s=1e9, **kwargs) as writer:
        for frame in batch:
            writer.append(frame)
    return Path(directory)
