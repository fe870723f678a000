"""Live ultrasound frames for the console: the worker forwards a throttled JPEG preview of the newest frame, and
the scan's telemetry WebSocket carries it (``type: frame``) beside the samples; the frames file still has all."""

from __future__ import annotations

import base64
import io
import itertools
import socket
import threading
import time
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from PIL import Image

from backend.db.tables import Role
from controller.job import Frame
from controller.worker.link import Link
from controller.worker.outbox import LIVE_FRAME_MAX_WIDTH_PX, Outbox, live_frame_message
from controller.worker.protocol import COMMANDS, EVENTS, LiveFrame, decode, encode
from tests.backend.conftest import Actor
from tests.backend.helpers import create_scan


def _frame(time_s: float, shape: tuple[int, int] = (48, 64), detection: dict[str, float] | None = None) -> Frame:
    rng = np.random.default_rng(round(time_s * 1000))
    return Frame(
        time_s=time_s,
        image=rng.integers(0, 255, size=shape, dtype=np.uint8),
        T_world_probe=np.eye(4),
        wrench_world=np.zeros(6),
        detection=detection,
    )


def _decode_jpeg(message: dict[str, Any] | LiveFrame) -> Image.Image:
    data = message["data_b64"] if isinstance(message, dict) else message.data_b64
    return Image.open(io.BytesIO(base64.b64decode(data)))


def test_a_live_frame_is_a_jpeg_of_the_frame_with_its_pose_and_detection() -> None:
    detection = {"present": 1.0, "confidence": 0.9, "x_px": 300.0, "y_px": 200.0, "lateral_offset_mm": float("nan")}
    message = live_frame_message(_frame(1.5, (480, 1280), detection))
    image = _decode_jpeg(message)
    assert message.media_type == "image/jpeg" and image.format == "JPEG"
    assert image.size == (message.width, message.height) == (LIVE_FRAME_MAX_WIDTH_PX, 240)
    assert message.scale == pytest.approx(0.5)
    assert message.T_world_probe == np.eye(4).tolist()
    again = decode(encode(message), EVENTS)  # NaN travels as null, like every other value on the link
    assert isinstance(again, LiveFrame) and again.detection is not None
    assert again.detection["lateral_offset_mm"] is None and again.detection["confidence"] == 0.9


def test_the_outbox_sends_only_the_newest_frames_at_most_at_the_live_rate() -> None:
    backend_sock, worker_sock = socket.socketpair()
    backend = Link(backend_sock, EVENTS)
    received: list[LiveFrame] = []

    def read() -> None:
        for message in backend.receive():
            if isinstance(message, LiveFrame):
                received.append(message)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    outbox = Outbox(Link(worker_sock, COMMANDS), live_frame_hz=10.0)
    outbox.start()
    times = [round(0.02 * k, 2) for k in range(51)]  # 50 Hz of frames over 1 s of job time
    for t in times:
        outbox.offer_frame(_frame(t, (8, 8)))
    outbox.close()
    worker_sock.close()
    reader.join(5.0)
    sent = [m.time_s for m in received]
    assert 1 <= len(sent) <= 11
    assert all(b - a >= 0.1 - 1e-9 for a, b in itertools.pairwise(sent)), sent
    assert sent[-1] == 1.0  # the newest offered frame is never held back


@pytest.fixture
def worker_options() -> dict[str, Any]:
    return {"job_params": {"ticks": 100_000, "frame_every": 5}}


def test_the_telemetry_websocket_carries_live_frames(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician = actors[Role.clinician]
    scan_id = create_scan(client, seeded, clinician.headers)
    assert client.post(f"/api/v1/scans/{scan_id}/start", headers=clinician.headers).status_code == 200
    token = clinician.headers["Authorization"].removeprefix("Bearer ")
    frames: list[dict[str, Any]] = []
    samples = 0
    deadline = time.monotonic() + 60.0
    with client.websocket_connect(f"/api/v1/scans/{scan_id}/telemetry?token={token}") as ws:
        while len(frames) < 3 and time.monotonic() < deadline:
            message = ws.receive_json()
            if message["type"] == "frame":
                frames.append(message)
            elif message["type"] == "telemetry":
                samples += 1
        client.post(f"/api/v1/scans/{scan_id}/stop", headers=clinician.headers)
        while ws.receive_json()["type"] != "end":
            pass
    assert len(frames) == 3 and samples > 0
    assert all(f["scan_id"] == scan_id and f["width"] == 8 and f["height"] == 8 for f in frames)
    assert _decode_jpeg(frames[0]).size == (8, 8)
    gaps = np.diff([f["time_s"] for f in frames])
    assert np.all(gaps >= 0.1 - 1e-9), gaps  # the hold job frames at 20 Hz; the preview is held to 10 Hz
