"""WebSockets authenticate like every other route and refuse with the documented close codes — through a real
uvicorn server, because a refusal before the handshake completes reaches a browser as a bare HTTP 403 (the test
client does not show the difference)."""

from __future__ import annotations

import asyncio
import json
import socket
import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
import uvicorn
import websockets
from fastapi.testclient import TestClient
from sqlalchemy.orm import Session

from backend.api.app import create_app
from backend.api.frontend import viewer_may_send
from backend.api.state import AppState
from backend.db.base import utcnow
from backend.db.tables import ForceSource, Role, Scan, ScanState
from tests.backend.conftest import Actor
from tests.backend.helpers import create_scan, ws_ticket

pytestmark = pytest.mark.sqlite_only


@pytest.fixture
def live_url(state: AppState) -> Iterator[str]:
    """The app on a real uvicorn server (its own thread and event loop) on a free loopback port."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(create_app(state=state), host="127.0.0.1", port=port, log_level="warning"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.05)
    yield f"127.0.0.1:{port}"
    server.should_exit = True
    thread.join(10)


def _close_code(url: str, headers: dict[str, str] | None = None) -> tuple[int | None, str]:
    async def run() -> tuple[int | None, str]:
        async with websockets.connect(url, additional_headers=headers or {}) as ws:
            with pytest.raises(websockets.ConnectionClosed) as closed:
                await ws.recv()
        return (
            closed.value.rcvd.code if closed.value.rcvd else None,
            closed.value.rcvd.reason if closed.value.rcvd else "",
        )

    return asyncio.run(run())


def _api(live_url: str, headers: dict[str, str]) -> httpx.Client:
    return httpx.Client(base_url=f"http://{live_url}/api/v1", headers=headers, timeout=30)


def _ticket(live_url: str, headers: dict[str, str]) -> str:
    with _api(live_url, headers) as api:
        return str(api.post("/auth/ws-ticket").json()["ticket"])


def test_refusals_arrive_as_close_codes_not_an_http_403(
    live_url: str, client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    scan_id = create_scan(client, seeded, actors[Role.clinician].headers)
    base = f"ws://{live_url}/api/v1/scans"
    token = actors[Role.clinician].headers["Authorization"].removeprefix("Bearer ")
    assert _close_code(f"{base}/{scan_id}/telemetry")[0] == 4401
    code, reason = _close_code(f"{base}/{scan_id}/telemetry?token={token}")
    assert code == 4401 and "not accepted in URLs" in reason
    assert _close_code(f"{base}/{scan_id}/telemetry?ticket=made-up")[0] == 4401
    integration = _ticket(live_url, actors[Role.integration].headers)
    code, reason = _close_code(f"{base}/{scan_id}/telemetry?ticket={integration}")
    assert code == 4403 and "role 'integration'" in reason
    unknown = _ticket(live_url, actors[Role.clinician].headers)
    assert _close_code(f"{base}/999999/telemetry?ticket={unknown}")[0] == 4404
    bad_id = _ticket(live_url, actors[Role.clinician].headers)
    assert _close_code(f"{base}/0/telemetry?ticket={bad_id}")[0] == 4422


def test_a_ticket_opens_one_socket_once(
    live_url: str, client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor], state: AppState
) -> None:
    headers = actors[Role.clinician].headers
    scan_id = _ended_scan(state, seeded, actors[Role.clinician].user_id)
    ticket = _ticket(live_url, headers)
    url = f"ws://{live_url}/api/v1/scans/{scan_id}/telemetry?ticket={ticket}"

    async def first_message() -> dict[str, Any]:
        async with websockets.connect(url) as ws:
            return dict(json.loads(await ws.recv()))

    end = asyncio.run(first_message())
    assert end == {"type": "end", "scan_id": scan_id, "state": "aborted", "reason": "operator abort"}
    code, reason = _close_code(url)  # the same ticket again
    assert code == 4401 and "already used" in reason


def test_a_bearer_header_works_for_programs(
    live_url: str, seeded: dict[str, int], actors: dict[Role, Actor], state: AppState
) -> None:
    scan_id = _ended_scan(state, seeded, actors[Role.clinician].user_id)

    async def first() -> dict[str, Any]:
        url = f"ws://{live_url}/api/v1/scans/{scan_id}/telemetry"
        async with websockets.connect(url, additional_headers=actors[Role.clinician].headers) as ws:
            return dict(json.loads(await ws.recv()))

    assert asyncio.run(first())["type"] == "end"


def test_a_ticket_does_not_outlive_its_session(
    live_url: str, client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    headers = actors[Role.clinician].headers
    scan_id = create_scan(client, seeded, headers)
    ticket = ws_ticket(client, headers)
    assert client.post("/api/v1/auth/logout", headers=headers).status_code == 204
    code, reason = _close_code(f"ws://{live_url}/api/v1/scans/{scan_id}/telemetry?ticket={ticket}")
    assert code == 4401 and "signed out" in reason


def test_the_scene_relay_authenticates_through_the_same_dependency(live_url: str, actors: dict[Role, Actor]) -> None:
    assert _close_code(f"ws://{live_url}/scene/ws")[0] == 4401
    integration = _ticket(live_url, actors[Role.integration].headers)
    assert _close_code(f"ws://{live_url}/scene/ws?ticket={integration}")[0] == 4403


def test_a_viewer_may_move_the_camera_but_not_press_the_scenes_buttons() -> None:
    import msgspec

    def frame(kind: str, **fields: object) -> bytes:
        return msgspec.msgpack.encode({"type": kind, **fields})

    assert viewer_may_send(frame("ViewerCameraMessage", fov=1.0))
    for kind in ("GuiUpdateMessage", "TransformControlsUpdateMessage", "GuiFormSubmitMessage", "SceneNodeDragMessage"):
        assert not viewer_may_send(frame(kind, uuid="record"))
    assert not viewer_may_send(b"\xff not msgpack")
    assert not viewer_may_send(msgspec.msgpack.encode(["ViewerCameraMessage"]))


def test_tickets_expire(state: AppState, actors: dict[Role, Actor]) -> None:
    from backend.errors import Unauthorized
    from backend.security import read_token
    from backend.services.ws_tickets import TicketBook

    claims = read_token(actors[Role.clinician].headers["Authorization"].removeprefix("Bearer "), state.signing_key)
    book = TicketBook(ttl_s=5)
    ticket = book.issue(claims)
    book._open = {k: (time.monotonic() - 1, c) for k, (_, c) in book._open.items()}  # as if 5 s had passed
    with pytest.raises(Unauthorized, match="expired"):
        book.redeem(ticket.ticket)


def _ended_scan(state: AppState, seeded: dict[str, int], user_id: int) -> int:
    with state.sessions() as db:
        scan = _scan(db, seeded, user_id)
        return scan.id


def _scan(db: Session, seeded: dict[str, int], user_id: int) -> Scan:
    now = utcnow()
    scan = Scan(
        patient_id=seeded["patient"],
        robot_id=seeded["robot"],
        preset_id=seeded["preset"],
        target_force_n=10.0,
        force_source=ForceSource.preset,
        job="hold",
        state=ScanState.aborted,
        abort_reason="operator abort",
        created_by_id=user_id,
        started_at=now,
        ended_at=now,
    )
    db.add(scan)
    db.commit()
    return scan
