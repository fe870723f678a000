"""A robot's 3D Slicer stream setting (issue 12): off unless enabled, loopback only unless ``allow_remote``.

The rules are ``controller.interop.slicer_stream.SlicerStreamConfig``'s, checked by building the config from each
field, so they live in one place and a refusal names the field (``slicer_stream.host``), the value and what is
allowed. The record adds two of its own: the host is an address to listen on (an IP address or ``localhost``, as
the config's loopback rule reads it; a host name could resolve elsewhere later), and the port is 1024–65535 (the
config's 0, any free port, is for tests; below 1024 needs root).
"""

from __future__ import annotations

import ipaddress
from typing import Annotated, Any

from pydantic import Field, StringConstraints, ValidationInfo, field_validator

from backend.schemas.common import Schema
from controller.errors import ConfigError
from controller.interop.slicer_stream import SLICER_PORT, SlicerStreamConfig

MIN_PORT, MAX_PORT = 1024, 65535
_DEFAULTS = SlicerStreamConfig()

DeviceName = Annotated[str, StringConstraints(min_length=1, max_length=20)]  # characters; bytes: the config's rule


def _config_rule(**fields: Any) -> None:
    """The config's own check of ``fields`` (the others at their defaults), as a validation error."""
    try:
        SlicerStreamConfig(**fields)
    except ConfigError as e:
        raise ValueError(str(e)) from None


class SlicerStreamSettings(Schema):
    """Tracked frames out to 3D Slicer over OpenIGTLink while the robot scans (Slicer connects as a client).

    A change replaces the whole setting: fields left out take their defaults."""

    enabled: bool = Field(False, description="stream this robot's scans to 3D Slicer")
    # Before ``host``: the host's check reads it (pydantic validates fields in this order).
    allow_remote: bool = Field(
        False, description="listen on a non-loopback address: OpenIGTLink has no authentication and the images leave"
    )
    host: Annotated[str, StringConstraints(strip_whitespace=True, min_length=1, max_length=64)] = Field(
        _DEFAULTS.host, description="address the stream listens on: loopback (127.0.0.1, ::1, localhost) by default"
    )
    port: int = Field(
        SLICER_PORT,
        description=f"TCP port Slicer connects to, {MIN_PORT}–{MAX_PORT} (PLUS Server takes 18944)",
        json_schema_extra={"minimum": MIN_PORT, "maximum": MAX_PORT},
    )
    image_device: DeviceName = _DEFAULTS.image_device
    probe_device: DeviceName = _DEFAULTS.probe_device
    state_device: DeviceName = _DEFAULTS.state_device

    @field_validator("host")
    @classmethod
    def _host(cls, host: str, info: ValidationInfo) -> str:
        if host != "localhost":
            try:
                ipaddress.ip_address(host)
            except ValueError:
                raise ValueError(
                    "the stream listens on an IP address of this machine (127.0.0.1, ::1) or localhost; "
                    "host names are not accepted"
                ) from None
        if "allow_remote" in info.data:  # else allow_remote itself is refused, and that error says so
            _config_rule(host=host, allow_remote=info.data["allow_remote"])
        return host

    @field_validator("port")
    @classmethod
    def _port(cls, port: int) -> int:
        if not MIN_PORT <= port <= MAX_PORT:
            raise ValueError(
                f"a TCP port {MIN_PORT}–{MAX_PORT} (below {MIN_PORT} needs root; the default is {SLICER_PORT})"
            )
        _config_rule(port=port)
        return port

    @field_validator("image_device", "probe_device", "state_device")
    @classmethod
    def _device(cls, name: str, info: ValidationInfo) -> str:
        assert info.field_name is not None  # a field validator always has its field
        _config_rule(**{info.field_name: name})
        return name

    def config(self) -> SlicerStreamConfig:
        """The controller's config of this setting (what the scan's worker builds from its parameters)."""
        return SlicerStreamConfig(**self.model_dump())
