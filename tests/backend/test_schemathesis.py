"""No input makes the server fail: a bounded schemathesis run over the whole OpenAPI document, once on a quiet
server and once under a concurrent load (a flood of wrong sign-ins, list reads and WebSocket tickets from other
threads, as a probe of the running console would send).

Every operation gets generated requests — valid ones and invalid ones — signed in as an admin (who may call
everything; the role rules have their own test), against a database with a few real records so that small
ids hit real rows. Each case gets a sign-in session of its own: a generated logout, password change or
"end every session" must not sign the run itself out. Checks: no 5xx, documented status codes and content
types, bodies matching their schemas. (schemathesis' pytest plugin does not run under this pytest version, so
the operations are driven here with hypothesis directly, which is what the plugin does, and sent through the
test's client.)
"""

from __future__ import annotations

import threading
from collections import Counter
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.checks import not_a_server_error
from schemathesis.generation.modes import GenerationMode
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from backend.api.state import AppState
from backend.db.tables import Role, User
from tests.backend.conftest import Actor, signed_in_headers

EXAMPLES = {GenerationMode.POSITIVE: 6, GenerationMode.NEGATIVE: 4}  # per operation: bounded in time
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]


def _send(client: TestClient, case: Any, headers: dict[str, str]) -> Any:
    """Send a generated case through the test's own client (one app, one lifespan)."""
    kwargs = case.as_transport_kwargs(base_url="http://testserver", headers=headers)
    body = {k: kwargs[k] for k in ("json", "files") if kwargs.get(k) is not None}
    data = kwargs.get("data")
    if isinstance(data, bytes | str):
        body["content"] = data
    elif data is not None:
        body["data"] = data
    return client.request(
        kwargs["method"], kwargs["url"], params=kwargs.get("params"), headers=kwargs.get("headers"), **body
    )


def _run(
    client: TestClient,
    operation: Any,
    mode: GenerationMode,
    headers: Callable[[], dict[str, str]],
    failures: list[str],
    statuses: Counter[int],
) -> None:
    @given(case=operation.as_strategy(generation_mode=mode))
    @settings(
        max_examples=EXAMPLES[mode],
        deadline=None,
        derandomize=True,
        database=None,
        suppress_health_check=list(HealthCheck),
    )
    def check(case: Any) -> None:
        signed_in = headers()
        response = _send(client, case, signed_in)
        statuses[response.status_code] += 1
        case.validate_response(response, checks=CHECKS, headers=signed_in)

    try:
        check()
    except Unsatisfiable:
        pass  # no invalid request exists for an operation without inputs (e.g. GET /health, negative mode)
    except (Exception, BaseExceptionGroup) as e:  # collect every operation's failure, report them together
        failures.append(f"{operation.label} [{mode.value}]: {str(e)[:600]}")


@contextmanager
def _concurrent_load(client: TestClient, reader: dict[str, str], on: bool) -> Iterator[Counter[int]]:
    """Other threads hammering the same server while the run goes on; yields their status counts."""
    seen: Counter[int] = Counter()
    stop = threading.Event()

    def hammer(i: int) -> None:
        while not stop.is_set():
            for response in (
                client.post("/api/v1/auth/token", data={"username": f"probe{i}", "password": "wrong guess"}),
                client.get("/api/v1/scans", headers=reader),
                client.post("/api/v1/auth/ws-ticket", headers=reader),
            ):
                seen[response.status_code] += 1

    with ThreadPoolExecutor(max_workers=4) as pool:
        futures = [pool.submit(hammer, i) for i in range(4 if on else 0)]
        try:
            yield seen
        finally:
            stop.set()
            for future in futures:
                future.result()


@pytest.mark.parametrize("load", [False, True], ids=["quiet", "under-load"])
def test_no_input_breaks_the_api(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor], load: bool
) -> None:
    admin = actors[Role.admin].headers
    create = {"patient_id": seeded["patient"], "robot_id": seeded["robot"], "preset_id": seeded["preset"]}
    for _ in range(2):
        assert client.post("/api/v1/scans", json=create, headers=admin).status_code == 201
    schema = schemathesis.openapi.from_dict(client.get("/openapi.json", headers=admin).json())
    with state.sessions() as db:
        admin_user = db.get(User, actors[Role.admin].user_id)
    assert admin_user is not None
    failures: list[str] = []
    statuses: Counter[int] = Counter()
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= 50
    with _concurrent_load(client, actors[Role.clinician].headers, on=load) as background:
        for operation in operations:
            for mode in EXAMPLES:
                _run(client, operation, mode, lambda: signed_in_headers(state, admin_user), failures, statuses)
    assert not failures, "\n\n".join(failures)
    assert not [s for s in background if s >= 500], background
    if load:
        assert sum(background.values()) > 50 and background[200] > 0, background
    # The run reached the handlers, not only the validation layer: it got successes and refusals.
    assert sum(n for s, n in statuses.items() if s < 300) > 50, statuses
    assert sum(n for s, n in statuses.items() if s == 422) > 50, statuses
    assert not [s for s in statuses if s >= 500]
