"""``create_app``: the FastAPI application with its lifespan (database, artifact store, workers, fitter)."""

from __future__ import annotations

import asyncio
import gc
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import anyio.to_thread
from fastapi import APIRouter, FastAPI
from fastapi.responses import JSONResponse

from backend.api import errors, extensions, frontend, middleware
from backend.api.deps import AnyUser
from backend.api.routers import (
    archive,
    audit,
    auth,
    clients,
    demonstrations,
    fhir,
    gain_models,
    health,
    patient_history,
    patients,
    presets,
    reviews,
    robots,
    scans,
    users,
    worklist,
)
from backend.api.state import AppState
from backend.archive.exports import ExportSender
from backend.artifacts import ArtifactStore
from backend.db import migrate
from backend.db.engine import make_engine, make_session_factory, session_scope
from backend.errors import ConfigError
from backend.schemas.common import ErrorBody
from backend.services import gain_models as gain_model_service
from backend.services import users as user_service
from backend.services.audit_sink import SINK_KEY, AuditSink
from backend.services.gain_models import GainFitter
from backend.services.housekeeping import Housekeeper
from backend.services.login_throttle import LoginThrottle
from backend.services.password_hashing import HashingPool
from backend.services.password_policy import PasswordPolicy
from backend.services.principals import PrincipalCache
from backend.services.reconcile import Reconciler
from backend.services.supervisor import Supervisor
from backend.services.telemetry import TelemetryHub
from backend.services.ws_tickets import TicketBook
from backend.settings import Settings

log = logging.getLogger(__name__)

API_PREFIX = "/api/v1"
ERROR_RESPONSES: dict[int | str, dict[str, Any]] = {
    status: {"model": ErrorBody, "description": description}
    for status, description in (
        (400, "the request body could not be parsed"),
        (401, "not signed in, or the token expired"),
        (403, "the role may not do this"),
        (404, "a named record does not exist"),
        (409, "the request clashes with the records' current state"),
        (413, "the request body is larger than this route accepts"),
        (422, "a value is outside what is allowed"),
        (502, "the hospital's archive refused what was sent or asked"),
        (503, "a part the request needs is busy or unavailable"),
    )
}


def build_state(settings: Settings) -> AppState:
    engine = make_engine(settings.resolved_database_url)
    sessions = make_session_factory(engine)
    audit_sink = AuditSink(make_session_factory(engine))
    sessions.configure(info={SINK_KEY: audit_sink})
    store = ArtifactStore(settings.resolved_artifact_dir)
    hub = TelemetryHub()
    supervisor = Supervisor(settings.worker, sessions, store, hub)
    reconciler = Reconciler(settings.worker, sessions, store, supervisor, hub)
    state = AppState(
        settings=settings,
        engine=engine,
        sessions=sessions,
        store=store,
        hub=hub,
        supervisor=supervisor,
        fitter=GainFitter(sessions, store),
        audit_sink=audit_sink,
        principals=PrincipalCache(),
        signing_key=settings.signing_key(),
        throttle=LoginThrottle(settings.auth),
        hasher=HashingPool(settings.auth.hash_concurrency, settings.auth.hash_queue),
        tickets=TicketBook(settings.auth.ws_ticket_ttl_s),
        password_policy=PasswordPolicy(settings.auth.password_min_length, settings.auth.password_min_score),
        export_sender=ExportSender(sessions, store, settings),
        reconciler=reconciler,
        housekeeper=Housekeeper(
            reconciler, engine, settings.worker.reconcile_period_s, settings.wal_checkpoint_period_s
        ),
    )
    if settings.setup_token is not None:
        state.setup_token = settings.setup_token.get_secret_value()
    return state


def _open(state: AppState) -> None:
    revision, head = migrate.current_revision(state.engine), migrate.head_revision()
    if revision != head:
        raise ConfigError(
            f"the database is at schema revision {revision!r}, this code needs {head!r}; run `sonospine db upgrade`"
        )
    state.store.ensure()
    state.store.sweep_temporaries()
    # Scans left active by a backend that died: ended now if their workers are gone, else once they are (the
    # housekeeping thread's passes); their files registered and their reports kept (backend.services.reconcile).
    reconciled = state.reconciler.run_once()
    with session_scope(state.sessions) as db:
        gain_model_service.fail_interrupted(db)
        needs_admin = user_service.count(db, people_only=True) == 0
    if reconciled.ended:
        log.warning("scans %s were active when the backend stopped; ended", [e.scan_id for e in reconciled.ended])
    if reconciled.waiting:
        log.warning("scans %s wait for the workers still driving their robots (pids)", reconciled.waiting)
    if needs_admin:
        log.warning("no users yet: create the first admin with the setup token %s", state.setup_token)


def create_app(settings: Settings | None = None, state: AppState | None = None) -> FastAPI:
    state = state or build_state(settings or Settings())

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        _open(state)
        state.hub.bind(asyncio.get_running_loop())
        state.audit_sink.start()
        state.export_sender.start()
        state.housekeeper.start()
        # Handlers are short and CPU-bound under the GIL: a few threads serve them faster than anyio's default 40,
        # which starve the event loop (it parses requests and sends responses) and thrash the GIL under load.
        anyio.to_thread.current_default_thread_limiter().total_tokens = state.settings.threadpool_size
        # Everything loaded so far (modules, models, metadata) lives as long as the process: keep it out of the
        # collector's full passes, which would otherwise walk it all every few hundred requests (latency spikes).
        gc.collect()
        gc.freeze()
        middleware.install_log_redaction()  # again: uvicorn configures its loggers after the app is made
        try:
            yield
        finally:
            await asyncio.to_thread(state.export_sender.stop)
            await asyncio.to_thread(state.supervisor.shutdown)
            await asyncio.to_thread(state.fitter.shutdown)
            await asyncio.to_thread(state.audit_sink.close)
            await asyncio.to_thread(state.housekeeper.stop)  # last: its final WAL checkpoint follows every write

    app = FastAPI(
        title="SonoSpine",
        version="1.0.0",
        summary="Clinical console for robotic ultrasound scoliosis assessment",
        lifespan=lifespan,
        # The OpenAPI document and its page are for signed-in users (below and in backend.api.frontend).
        openapi_url=None,
        docs_url=None,
        redoc_url=None,
    )
    app.state.sonospine = state
    errors.install(app)
    api = APIRouter(prefix=API_PREFIX, responses=ERROR_RESPONSES)
    for module in (
        auth,
        health,
        users,
        clients,
        patients,
        presets,
        robots,
        demonstrations,
        gain_models,
        scans,
        archive,
        fhir,
        audit,
    ):
        api.include_router(module.router)
    for module in (worklist, reviews, patient_history):  # the clinic's day: worklist, sign-off, record history
        api.include_router(module.router)
    app.include_router(api)

    @app.get("/openapi.json", include_in_schema=False)
    async def openapi(_: AnyUser) -> JSONResponse:
        """The OpenAPI document, for signed-in users and clients (the page at /docs fetches it with the token)."""
        return JSONResponse(app.openapi())

    extensions.apply(app)
    frontend.install(app)  # the browser console and its 3D scene, when the frontend package is installed
    public_url = state.settings.public_url
    app.add_middleware(
        middleware.SecurityMiddleware,
        policy=lambda: middleware.header_policy(public_url, frontend.scene_script_hashes),
    )
    middleware.install_log_redaction()
    return app
