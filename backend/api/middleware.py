"""What every response and request passes through: security headers, per-route body-size limits, and access logs
that never contain a credential.

**Headers.** Each response gets a Content-Security-Policy for what it is (the console's pages, the embedded viser
scene, the API docs, or plain API data), ``X-Content-Type-Options: nosniff``, ``X-Frame-Options: SAMEORIGIN``
(the console frames only its own scene), a strict referrer policy, cross-origin isolation of windows and
resources, a Permissions-Policy that switches off camera, microphone and location, ``Cache-Control: no-store``
on API data (patient data stays out of shared caches), and HSTS when the configured public URL is https.

**Body sizes.** A request body is read at most up to its route's limit (``BODY_LIMITS``; 64 KiB by default, a
demonstration up to 6 MiB), checked against ``Content-Length`` before reading and counted while reading: a 50 MB
body is refused with 413 after 64 KiB, never held in memory.

**Logs.** ``?ticket=``, ``?token=`` and other credential parameters are replaced by ``***`` in uvicorn's access
and WebSocket log lines.
"""

from __future__ import annotations

import json
import logging
import re
from collections.abc import Callable
from dataclasses import dataclass

from starlette.types import ASGIApp, Message, Receive, Scope, Send

KIB = 1024
MIB = 1024 * KIB
DEFAULT_BODY_LIMIT = 64 * KIB


@dataclass(frozen=True)
class BodyLimit:
    method: str
    path: re.Pattern[str]
    max_bytes: int
    why: str


BODY_LIMITS: tuple[BodyLimit, ...] = (
    BodyLimit(
        "POST",
        re.compile(r"^/api/v1/demonstrations/sessions/[^/]+/demonstrations$"),
        6 * MIB,
        "one sonospine.demo/1 demonstration: at most 6,001 samples (300 s at 20 Hz)",
    ),
)


def body_limit(method: str, path: str) -> BodyLimit | None:
    for rule in BODY_LIMITS:
        if rule.method == method and rule.path.match(path):
            return rule
    return None


# --- Content-Security-Policy --------------------------------------------------------------------------------

_COMMON = {
    "default-src": "'self'",
    "base-uri": "'self'",
    "object-src": "'none'",
    "form-action": "'self'",
    "frame-ancestors": "'self'",
}
# The console: its own scripts and styles only. Style *attributes* are allowed (not <style> elements or inline
# scripts): pages size and place elements through them, and they cannot run code.
CONSOLE_CSP = {
    **_COMMON,
    "script-src": "'self'",
    "style-src": "'self'",
    "style-src-attr": "'unsafe-inline'",
    "img-src": "'self' data: blob:",
    "connect-src": "'self'",
    "frame-src": "'self'",
    "worker-src": "'self'",
}
# The API docs (Swagger UI, served from the package): React sets style attributes; schemas may show data: images.
DOCS_CSP = {**CONSOLE_CSP, "style-src": "'self' 'unsafe-inline'"}
# Plain API data: nothing may run or be framed.
API_CSP = {"default-src": "'none'", "frame-ancestors": "'none'", "base-uri": "'none'", "form-action": "'none'"}


def scene_csp(script_hashes: tuple[str, ...]) -> dict[str, str]:
    """viser's client page: its bootstrap script and the app it unpacks (allowed by hash, nothing else inline),
    WebAssembly for its decoders, the styles its UI library injects, and workers and images from blobs.

    The app needs ``'unsafe-eval'``: the glue of its WebAssembly modules (emscripten's embind) builds functions
    from strings at run time. Only this page gets it; its scripts are still only the two hashed ones."""
    return {
        **_COMMON,
        "script-src": " ".join(
            ["'self'", "'wasm-unsafe-eval'", "'unsafe-eval'", *(f"'sha256-{h}'" for h in script_hashes)]
        ),
        "style-src": "'self' 'unsafe-inline'",
        "img-src": "'self' data: blob:",
        "font-src": "'self' data:",
        "connect-src": "'self' data: blob:",
        "worker-src": "'self' blob:",
    }


def render_csp(policy: dict[str, str]) -> str:
    return "; ".join(f"{k} {v}" for k, v in policy.items())


@dataclass(frozen=True)
class HeaderPolicy:
    hsts: bool  # the public URL is https
    # path prefix -> CSP, first match wins; anything else is a console page or a static file
    csp_by_prefix: tuple[tuple[str, str], ...]
    console_csp: str

    def csp_for(self, path: str) -> str:
        for prefix, csp in self.csp_by_prefix:
            if path.startswith(prefix):
                return csp
        return self.console_csp


def header_policy(public_url: str, scene_hashes: Callable[[], tuple[str, ...]]) -> HeaderPolicy:
    csp_scene = render_csp(scene_csp(scene_hashes()))
    api = render_csp(API_CSP)
    return HeaderPolicy(
        hsts=public_url.startswith("https://"),
        csp_by_prefix=(
            ("/api/", api),
            ("/openapi.json", api),
            ("/scene/", csp_scene),
            ("/docs", render_csp(DOCS_CSP)),
        ),
        console_csp=render_csp(CONSOLE_CSP),
    )


_STATIC_HEADERS = (
    (b"x-content-type-options", b"nosniff"),
    (b"x-frame-options", b"SAMEORIGIN"),
    (b"referrer-policy", b"no-referrer"),
    (b"cross-origin-opener-policy", b"same-origin"),
    (b"cross-origin-resource-policy", b"same-origin"),
    (b"permissions-policy", b"camera=(), microphone=(), geolocation=(), payment=(), usb=(), serial=()"),
)


class SecurityMiddleware:
    """Pure ASGI (no per-request task or copy of the body): headers on every HTTP response, body limits."""

    def __init__(self, app: ASGIApp, policy: Callable[[], HeaderPolicy]) -> None:
        self.app = app
        self._policy = policy  # built on first use: the scene's script hashes need the viser package's page
        self._built: HeaderPolicy | None = None

    @property
    def policy(self) -> HeaderPolicy:
        if self._built is None:
            self._built = self._policy()
        return self._built

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path: str = scope["path"]
        csp = self.policy.csp_for(path).encode()
        api_data = path.startswith("/api/")
        hsts = self.policy.hsts

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                present = {k.lower() for k, _ in headers}
                headers.extend(h for h in _STATIC_HEADERS if h[0] not in present)
                headers.append((b"content-security-policy", csp))
                if api_data and b"cache-control" not in present:
                    headers.append((b"cache-control", b"no-store"))
                if hsts:
                    headers.append((b"strict-transport-security", b"max-age=31536000; includeSubDomains"))
                message = {**message, "headers": headers}
            await send(message)

        refusal = await self._read_limited(scope, receive)
        if isinstance(refusal, _Refusal):
            await _send_json(send_with_headers, refusal.status, refusal.body)
            return
        await self.app(scope, refusal or receive, send_with_headers)

    async def _read_limited(self, scope: Scope, receive: Receive) -> _Refusal | Receive | None:
        """None: no body expected, pass ``receive`` on. Else the buffered body's replay, or why it is refused."""
        method: str = scope["method"]
        if method in ("GET", "HEAD", "OPTIONS"):
            return None
        rule = body_limit(method, scope["path"])
        limit = rule.max_bytes if rule else DEFAULT_BODY_LIMIT
        why = rule.why if rule else "a JSON record"
        declared = _content_length(scope)
        if declared == -1:
            return _Refusal(400, {"detail": "Content-Length is not a number", "code": "bad_request"})
        if declared is not None and declared > limit:
            return _too_large(method, scope["path"], f"{declared:,} bytes", limit, why)
        chunks: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] != "http.request":  # the client went away; let the app see the disconnect
                chunks_done = b"".join(chunks)
                return _replay(chunks_done, receive, final=message)
            body = message.get("body", b"")
            size += len(body)
            if size > limit:
                return _too_large(method, scope["path"], f"more than {limit:,} bytes", limit, why)
            chunks.append(body)
            if not message.get("more_body", False):
                return _replay(b"".join(chunks), receive)


@dataclass(frozen=True)
class _Refusal:
    status: int
    body: dict[str, str]


def _too_large(method: str, path: str, got: str, limit: int, why: str) -> _Refusal:
    return _Refusal(
        413,
        {
            "detail": f"the request body is {got}; {method} {path} accepts at most {limit:,} bytes ({why})",
            "code": "body_too_large",
        },
    )


def _content_length(scope: Scope) -> int | None:
    for key, value in scope.get("headers", []):
        if key == b"content-length":
            try:
                return int(value)
            except ValueError:
                return -1
    return None


def _replay(body: bytes, receive: Receive, final: Message | None = None) -> Receive:
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            if final is not None and not body:
                return final
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()

    return replay


async def _send_json(send: Send, status: int, body: dict[str, str]) -> None:
    data = json.dumps(body).encode()
    await send(
        {
            "type": "http.response.start",
            "status": status,
            "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(data)).encode())],
        }
    )
    await send({"type": "http.response.body", "body": data})


# --- logs -------------------------------------------------------------------------------------------------

_CREDENTIAL_PARAM = re.compile(
    r"(?i)\b(ticket|token|access_token|refresh_token|client_secret|password|setup_token)=[^&\s\"']*"
)


def redact(text: str) -> str:
    return _CREDENTIAL_PARAM.sub(lambda m: f"{m.group(1)}=***", text)


class RedactCredentials(logging.Filter):
    """Rewrites credential query parameters in a record's message and arguments (uvicorn logs the full path)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        return True


def install_log_redaction() -> None:
    for name in ("uvicorn.access", "uvicorn.error", "uvicorn"):
        logger = logging.getLogger(name)
        if not any(isinstance(f, RedactCredentials) for f in logger.filters):
            logger.addFilter(RedactCredentials())
