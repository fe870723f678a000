"""No input makes the server fail: a bounded schemathesis run over the whole OpenAPI document.

Every operation gets generated requests — valid ones and invalid ones — signed in as an admin (who may call
everything; the role rules have their own test), against a database with a few real records so that small
ids hit real rows. Checks: no 5xx, documented status codes and content types, bodies matching their schemas.
(schemathesis' pytest plugin does not run under this pytest version, so the operations are driven here with
hypothesis directly, which is what the plugin does, and sent through the test's client.)
"""

from __future__ import annotations

from collections import Counter
from typing import Any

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
    headers: dict[str, str],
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
        response = _send(client, case, headers)
        statuses[response.status_code] += 1
        case.validate_response(response, checks=CHECKS, headers=headers)

    try:
        check()
    except Unsatisfiable:
        pass  # no invalid request exists for an operation without inputs (e.g. GET /health, negative mode)
    except (Exception, BaseExceptionGroup) as e:  # collect every operation's failure, report them together
        failures.append(f"{operation.label} [{mode.value}]: {str(e)[:600]}")


def test_no_input_breaks_the_api(
    client: TestClient, state: AppState, seeded: dict[str, int], admin: dict[str, str]
) -> None:
    create = {"patient_id": seeded["patient"], "robot_id": seeded["robot"], "preset_id": seeded["preset"]}
    for _ in range(2):
        assert client.post("/api/v1/scans", json=create, headers=admin).status_code == 201
    schema = schemathesis.openapi.from_dict(client.get("/openapi.json").json())
    failures: list[str] = []
    statuses: Counter[int] = Counter()
    operations = [result.ok() for result in schema.get_all_operations()]
    assert len(operations) >= 50
    for operation in operations:
        for mode in EXAMPLES:
            _run(client, operation, mode, admin, failures, statuses)
    assert not failures, "\n\n".join(failures)
    # The run reached the handlers, not only the validation layer: it got successes and refusals.
    assert sum(n for s, n in statuses.items() if s < 300) > 50, statuses
    assert sum(n for s, n in statuses.items() if s == 422) > 50, statuses
    assert not [s for s in statuses if s >= 500]
