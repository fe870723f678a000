"""Machine clients of hospital systems (OAuth 2.0 client credentials): admins make them and rotate secrets."""

from __future__ import annotations

from fastapi import APIRouter

from backend.api.deps import AdminOnly, IdPath, Limit, Offset, SessionDep, StateDep
from backend.schemas.clients import ClientCreate, ClientPublic, ClientRotate, ClientSecret, ClientUpdate
from backend.schemas.common import Page
from backend.services import clients

router = APIRouter(prefix="/clients", tags=["clients"])


@router.get("", response_model=Page[ClientPublic])
def list_clients(db: SessionDep, _: AdminOnly, limit: Limit = 100, offset: Offset = 0) -> Page[ClientPublic]:
    return clients.list_clients(db, limit=limit, offset=offset)


@router.post("", response_model=ClientSecret, status_code=201)
def create_client(body: ClientCreate, db: SessionDep, by: AdminOnly) -> ClientSecret:
    """A client for a hospital system, acting as an integration account with the given scopes. The secret is in
    this response only; it signs in with ``grant_type=client_credentials`` at ``POST /auth/token``."""
    return clients.create(db, body, by)


@router.get("/{client_pk}", response_model=ClientPublic)
def get_client(client_pk: IdPath, db: SessionDep, _: AdminOnly) -> ClientPublic:
    return ClientPublic.model_validate(clients.load(db, client_pk))


@router.patch("/{client_pk}", response_model=ClientPublic)
def update_client(
    client_pk: IdPath, body: ClientUpdate, db: SessionDep, by: AdminOnly, state: StateDep
) -> ClientPublic:
    """Rename, change scopes, or deactivate (its tokens stop working at the next request)."""
    client = clients.update(db, client_pk, body, by)
    state.principals.invalidate_client(client.id)
    return ClientPublic.model_validate(client)


@router.post("/{client_pk}/rotate-secret", response_model=ClientSecret)
def rotate_secret(
    client_pk: IdPath, db: SessionDep, by: AdminOnly, state: StateDep, body: ClientRotate | None = None
) -> ClientSecret:
    """A new secret (in this response only); the previous one keeps working for ``previous_valid_s``."""
    grace_s = body.previous_valid_s if body and body.previous_valid_s is not None else None
    return clients.rotate(db, client_pk, by, state.settings.auth.client_secret_grace_s if grace_s is None else grace_s)
