"""Tracked frames out to 3D Slicer (SlicerIGT), over OpenIGTLink, as PLUS Server would send them.

Per frame: an IMAGE named ``Image_Reference`` whose matrix is the image-to-reference transform (pixel i, j, k ->
reference [mm]), and a TRANSFORM ``ProbeToReference`` (the probe pose [mm]); the scan's state as a STRING
``ScanState`` whenever it changes (and to every client that connects later). The reference frame is the robot's base
frame, in millimetres, as Slicer's RAS. SlicerIGT's Volume reconstruction takes ``Image_Reference`` as its input
image directly, and the Volume reslice driver reslices along it (or along ``ProbeToReference``).

Off by default (``SlicerStreamConfig.enabled``); loopback only unless ``allow_remote`` is set, because OpenIGTLink
has no authentication and the images are a patient's. Publishing never blocks the caller: a client that falls behind
loses its oldest messages (``dropped``).
"""

from __future__ import annotations

import ipaddress
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import pyigtl

from controller.errors import ConfigError
from controller.interop.igtl import IgtlServer
from controller.types import FloatArray

SLICER_PORT = 18945  # PLUS Server takes 18944; Slicer connects to any port as a client


@dataclass(frozen=True)
class SlicerStreamConfig:
    enabled: bool = False
    host: str = "127.0.0.1"
    port: int = SLICER_PORT  # 0: any free port (tests)
    allow_remote: bool = False  # listen on a non-loopback address (the images leave this machine)
    image_device: str = "Image_Reference"
    probe_device: str = "ProbeToReference"
    state_device: str = "ScanState"

    def __post_init__(self) -> None:
        if not (0 <= self.port <= 65535):
            raise ConfigError(f"slicer stream port={self.port} is not allowed; allowed: 0–65535")
        if not self.allow_remote and not _is_loopback(self.host):
            raise ConfigError(
                f"slicer stream host={self.host!r} is not a loopback address; OpenIGTLink has no authentication, "
                "so streaming a patient's images off this machine needs allow_remote=True"
            )
        for name in ("image_device", "probe_device", "state_device"):
            value = getattr(self, name)
            if not (0 < len(value.encode()) <= 20):
                raise ConfigError(f"slicer stream {name}={value!r}: OpenIGTLink device names are 1–20 bytes")


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def T_reference_image_mm(T_reference_probe_m: FloatArray, T_probe_image_mm: FloatArray) -> FloatArray:
    """(4, 4) pixel (i, j, k) -> reference [mm], from the probe pose [m] and the calibration's image-to-probe [mm]."""
    return T_reference_probe_mm(T_reference_probe_m) @ np.asarray(T_probe_image_mm, dtype=float)


def T_reference_probe_mm(T_reference_probe_m: FloatArray) -> FloatArray:
    T = np.array(T_reference_probe_m, dtype=float)
    T[:3, 3] *= 1e3
    return T


class SlicerStream:
    """A running stream (an OpenIGTLink server that Slicer's OpenIGTLinkIF connects to as a client)."""

    def __init__(self, config: SlicerStreamConfig) -> None:
        self.config = config
        self._server = IgtlServer(config.host, config.port)
        self.port = self._server.port
        self.frames = 0
        self._state: str | None = None

    @property
    def clients(self) -> int:
        return self._server.clients

    @property
    def dropped(self) -> int:
        return self._server.dropped

    def frame(
        self,
        pixels: npt.NDArray[np.uint8] | npt.NDArray[np.uint16],
        T_reference_image_mm: FloatArray,
        T_reference_probe_mm: FloatArray,
        time_utc_s: float,
    ) -> None:
        """One tracked frame: ``pixels`` (rows, columns), stamped ``time_utc_s`` (when it was taken, s since 1970)."""
        image = np.ascontiguousarray(pixels)[np.newaxis]  # (1, rows, columns): i × j × 1, as PLUS sends a frame
        c = self.config
        self._server.send(
            pyigtl.ImageMessage(
                image,
                ijk_to_world_matrix=np.asarray(T_reference_image_mm, dtype=float),
                world_coordinate_system="ras",
                timestamp=time_utc_s,
                device_name=c.image_device,
            )
        )
        self._server.send(
            pyigtl.TransformMessage(T_reference_probe_mm, timestamp=time_utc_s, device_name=c.probe_device)
        )
        self.frames += 1

    def state(self, state: str, time_utc_s: float) -> None:
        """The scan's state (e.g. "sweep"); sent when it changes, and to clients that connect later."""
        if state != self._state:
            self._state = state
            message = pyigtl.StringMessage(state, timestamp=time_utc_s, device_name=self.config.state_device)
            self._server.send(message, sticky=True)

    def close(self) -> None:
        self._server.close()


def open_slicer_stream(config: SlicerStreamConfig) -> SlicerStream | None:
    """The stream, or None when it is not enabled (the default)."""
    return SlicerStream(config) if config.enabled else None
