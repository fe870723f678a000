"""The composition root: a robot record's 3D Slicer stream becomes the scan's tracked-frame sink, or is refused
before anything starts."""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Any

import pytest

from controller.errors import ConfigError
from controller.interop.slicer_stream import SlicerStream
from controller.worker.rig import scan_job


def _params(phantom_dir: Path, slicer_stream: dict[str, Any] | None) -> dict[str, Any]:
    robot = {"kind": "sim", "name": "sim-table", "slicer_stream": slicer_stream}
    return {"phantom_dir": str(phantom_dir), "target_force_n": 9.0, "robot": robot}


def test_a_robot_whose_stream_is_on_gives_its_scan_a_listening_slicer_stream(phantom_dir: Path) -> None:
    parts = scan_job(_params(phantom_dir, {"enabled": True, "port": 0})).make_parts()
    stream = parts.tracked_frames
    assert isinstance(stream, SlicerStream)
    try:
        with socket.create_connection(("127.0.0.1", stream.port), timeout=5.0):
            pass  # Slicer's OpenIGTLinkIF connects here
    finally:
        stream.close()


@pytest.mark.parametrize("setting", [None, {}, {"enabled": False, "port": 18945}])
def test_a_robot_whose_stream_is_off_or_never_set_streams_nothing(phantom_dir: Path, setting: Any) -> None:
    assert scan_job(_params(phantom_dir, setting)).make_parts().tracked_frames is None


@pytest.mark.parametrize(
    ("setting", "message"),
    [
        ({"enabled": True, "host": "10.1.2.3"}, "not a loopback address"),
        ({"enabled": True, "port": 70000}, "port=70000"),
        ({"enabled": True, "colour": "red"}, "slicer_stream"),
    ],
)
def test_a_stream_setting_that_cannot_be_used_refuses_the_scan_before_it_starts(
    phantom_dir: Path, setting: dict[str, Any], message: str
) -> None:
    with pytest.raises(ConfigError, match=message):
        scan_job(_params(phantom_dir, setting))
