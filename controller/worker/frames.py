"""The frames file: an append-only sequence of records, each one ultrasound frame with its pose and wrench.

Record layout (little-endian): ``b"SSF1"``, header length H (u32), payload length P (u32), CRC-32 of header and
payload (u32), H bytes of JSON header (``time_s``, ``shape``, ``dtype``, ``T_world_probe``, ``wrench_world``,
``detection``), P bytes of image (row-major). A process killed mid-write leaves at most one torn record at
the end, which ``read_frames`` detects (length or CRC) and ignores, so every complete frame stays readable.
"""

from __future__ import annotations

import json
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np
import numpy.typing as npt

from controller.job import Frame

MAGIC = b"SSF1"
_PREFIX = struct.Struct("<4sIII")


@dataclass(frozen=True)
class FrameRecord:
    time_s: float
    image: npt.NDArray[np.uint8]
    T_world_probe: npt.NDArray[np.float64]
    wrench_world: npt.NDArray[np.float64]
    detection: dict[str, float] | None


def encode_frame(frame: Frame) -> bytes:
    image = np.ascontiguousarray(frame.image, dtype=np.uint8)
    header = json.dumps(
        {
            "time_s": frame.time_s,
            "shape": list(image.shape),
            "dtype": "uint8",
            "T_world_probe": np.asarray(frame.T_world_probe, dtype=float).tolist(),
            "wrench_world": np.asarray(frame.wrench_world, dtype=float).tolist(),
            "detection": frame.detection,
        }
    ).encode()
    payload = image.tobytes()
    crc = zlib.crc32(payload, zlib.crc32(header))
    return _PREFIX.pack(MAGIC, len(header), len(payload), crc) + header + payload


def write_frame(f: BinaryIO, frame: Frame) -> None:
    f.write(encode_frame(frame))


def read_frames(path: Path) -> Iterator[FrameRecord]:
    """Every complete record in order; stops quietly at a torn last record (what a crash leaves)."""
    with path.open("rb") as f:
        while True:
            prefix = f.read(_PREFIX.size)
            if len(prefix) < _PREFIX.size:
                return
            magic, n_header, n_payload, crc = _PREFIX.unpack(prefix)
            if magic != MAGIC:
                return
            header, payload = f.read(n_header), f.read(n_payload)
            if len(header) < n_header or len(payload) < n_payload or zlib.crc32(payload, zlib.crc32(header)) != crc:
                return
            meta = json.loads(header)
            yield FrameRecord(
                time_s=float(meta["time_s"]),
                image=np.frombuffer(payload, dtype=np.uint8).reshape(meta["shape"]),
                T_world_probe=np.asarray(meta["T_world_probe"], dtype=float),
                wrench_world=np.asarray(meta["wrench_world"], dtype=float),
                detection=meta.get("detection"),
            )
