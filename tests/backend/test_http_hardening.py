"""Every response carries its security headers; bodies are bounded per route; the API document, the docs page
and the health details need a sign-in; credentials never reach the access log; export links never follow the
request's Host header."""

from __future__ import annotations

import logging
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from backend.api import middleware
from backend.api.frontend import scene_script_hashes
from backend.db.tables import Role
from tests.backend.conftest import Actor


def _csp(response: object) -> dict[str, str]:
    header = response.headers["content-security-policy"]  # type: ignore[attr-defined]
    return dict(part.strip().split(" ", 1) for part in header.split(";"))


@pytest.mark.parametrize(
    "path", ["/api/v1/health", "/api/v1/auth/me", "/", "/patients", "/docs", "/static/js/main.js", "/scene/"]
)
def test_every_response_has_the_security_headers(client: TestClient, path: str) -> None:
    response = client.get(path)
    assert response.headers["x-content-type-options"] == "nosniff"
    assert response.headers["x-frame-options"] == "SAMEORIGIN"
    assert response.headers["referrer-policy"] == "no-referrer"
    assert "camera=()" in response.headers["permissions-policy"]
    csp = _csp(response)
    assert csp.get("object-src") == "'none'" or csp["default-src"] == "'none'"
    assert "'unsafe-inline'" not in csp.get("script-src", "")
    if path != "/scene/":  # viser's WebAssembly glue needs eval; no other page gets it
        assert "'unsafe-eval'" not in csp.get("script-src", "")


def test_api_data_may_not_run_or_be_framed_or_cached(client: TestClient, admin: dict[str, str]) -> None:
    response = client.get("/api/v1/patients", headers=admin)
    csp = _csp(response)
    assert csp["default-src"] == "'none'" and csp["frame-ancestors"] == "'none'"
    assert response.headers["cache-control"] == "no-store"  # patient data stays out of shared caches


def test_the_console_runs_only_its_own_scripts(client: TestClient) -> None:
    csp = _csp(client.get("/patients"))
    assert csp["script-src"] == "'self'" and csp["style-src"] == "'self'" and csp["frame-ancestors"] == "'self'"
    assert csp["connect-src"] == "'self'"  # its API and its WebSockets, nothing else


def test_the_scene_page_allows_exactly_vipers_own_scripts(client: TestClient) -> None:
    csp = _csp(client.get("/scene/"))
    hashes = scene_script_hashes()
    assert len(hashes) == 2  # the bootstrap and the application it unpacks
    for digest in hashes:
        assert f"'sha256-{digest}'" in csp["script-src"]
    assert "'wasm-unsafe-eval'" in csp["script-src"] and "'unsafe-inline'" not in csp["script-src"]


def test_hsts_follows_an_https_public_url() -> None:
    assert middleware.header_policy("https://sonospine.example", lambda: ()).hsts
    assert not middleware.header_policy("http://127.0.0.1:8000", lambda: ()).hsts


def test_a_body_over_the_routes_limit_is_refused_before_it_is_read(client: TestClient, admin: dict[str, str]) -> None:
    huge = b"{" + b" " * (50 * 1024 * 1024) + b"}"
    declared = client.post("/api/v1/patients", content=huge, headers={**admin, "Content-Type": "application/json"})
    assert declared.status_code == 413 and declared.json()["code"] == "body_too_large"
    assert "at most 65,536 bytes" in declared.json()["detail"]

    read: list[int] = []

    def chunks() -> Iterator[bytes]:  # no Content-Length: counted while reading, abandoned past the limit
        for _ in range(50 * 16):
            read.append(1)
            yield b" " * 65_536

    streamed = client.post("/api/v1/patients", content=chunks(), headers={**admin, "Content-Type": "application/json"})
    assert streamed.status_code == 413
    assert client.get("/api/v1/patients", headers=admin).json()["total"] == 0  # nothing stored


def test_a_demonstration_may_be_larger_than_a_record_but_bounded(client: TestClient, admin: dict[str, str]) -> None:
    path = "/api/v1/demonstrations/sessions/1/demonstrations"
    big = b"{" + b" " * (7 * 1024 * 1024) + b"}"
    refused = client.post(path, content=big, headers={**admin, "Content-Type": "application/json"})
    assert refused.status_code == 413 and "6,291,456 bytes" in refused.json()["detail"]
    assert "6,001 samples" in refused.json()["detail"]
    within = client.post(
        path, content=b"{" + b" " * (1024 * 1024) + b"}", headers={**admin, "Content-Type": "application/json"}
    )
    assert within.status_code in (404, 422)  # read and judged: no such session / not a demonstration


def test_the_api_document_and_details_need_a_sign_in(client: TestClient, actors: dict[Role, Actor]) -> None:
    assert client.get("/openapi.json").status_code == 401
    assert client.get("/api/v1/health/details").status_code == 401
    assert client.get("/api/v1/health").json() == {"status": "ok"}
    docs = client.get("/docs")  # the page itself holds nothing; it fetches the document with the user's token
    assert docs.status_code == 200 and "/static/js/docs.js" in docs.text and "cdn" not in docs.text.lower()
    assert client.get("/static/vendor/swagger-ui/swagger-ui-bundle.js").status_code == 200
    integration = actors[Role.integration].headers
    assert client.get("/openapi.json", headers=integration).json()["paths"]


def test_credentials_in_urls_never_reach_the_log() -> None:
    record = logging.LogRecord(
        "uvicorn.access",
        logging.INFO,
        __file__,
        1,
        '%s - "%s %s HTTP/%s" %d',
        ("127.0.0.1:5000", "GET", "/api/v1/scans/3/telemetry?ticket=abc.DEF-123&x=1", "1.1", 101),
        None,
    )
    middleware.RedactCredentials().filter(record)
    line = record.getMessage()
    assert "abc.DEF-123" not in line and "ticket=***&x=1" in line
    assert middleware.redact("/setup?token=s3cret") == "/setup?token=***"
    assert middleware.redact("/x?client_secret=a&refresh_token=b") == "/x?client_secret=***&refresh_token=***"


def test_the_access_log_filter_is_installed_on_uvicorns_loggers(client: TestClient) -> None:
    for name in ("uvicorn.access", "uvicorn.error"):
        assert any(isinstance(f, middleware.RedactCredentials) for f in logging.getLogger(name).filters)


def test_reading_stops_at_the_limit() -> None:
    """A body without Content-Length is read only until it passes the route's limit; the app never sees it."""
    import asyncio

    reads = 0

    async def receive() -> dict[str, object]:
        nonlocal reads
        reads += 1
        return {"type": "http.request", "body": b" " * 65_536, "more_body": True}  # an endless stream

    sent: list[dict[str, object]] = []

    async def send(message: dict[str, object]) -> None:
        sent.append(message)

    async def app(scope: object, receive: object, send: object) -> None:
        raise AssertionError("the app must not be called with an over-long body")

    guard = middleware.SecurityMiddleware(app, policy=lambda: middleware.header_policy("http://x", lambda: ()))
    scope = {"type": "http", "method": "POST", "path": "/api/v1/patients", "headers": []}
    asyncio.run(guard(scope, receive, send))  # type: ignore[arg-type]
    assert sent[0]["status"] == 413 and reads == 2  # 64 KiB allowed: the second chunk passes it
