from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import FileResponse

from backend.api.deps import GainEditor, GainReader, IdPath, Limit, Offset, SessionDep, StateDep
from backend.errors import NotFound
from backend.schemas.common import Page
from backend.schemas.demonstrations import GainModelApproval, GainModelFit, GainModelPublic
from backend.services import gain_models

router = APIRouter(prefix="/gain-models", tags=["gain-models"])


@router.get("", response_model=Page[GainModelPublic])
def list_gain_models(
    db: SessionDep, _: GainReader, approved: bool | None = None, limit: Limit = 100, offset: Offset = 0
) -> Page[GainModelPublic]:
    return gain_models.list_models(db, limit=limit, offset=offset, approved=approved)


@router.post("", response_model=GainModelPublic, status_code=202)
def fit_gain_model(body: GainModelFit, db: SessionDep, by: GainEditor, app: StateDep) -> GainModelPublic:
    """Fit in the background; poll ``GET /gain-models/{id}`` for ``progress`` and ``state``."""
    return gain_models.request_fit(db, app.store, body, by, app.fitter)


@router.get("/{model_id}", response_model=GainModelPublic)
def get_gain_model(model_id: IdPath, db: SessionDep, _: GainReader) -> GainModelPublic:
    return gain_models.public(gain_models.load(db, model_id))


@router.post("/{model_id}/approve", response_model=GainModelPublic)
def approve_gain_model(
    model_id: IdPath, body: GainModelApproval, db: SessionDep, by: GainEditor, app: StateDep
) -> GainModelPublic:
    """A second person (not the one who fitted it) confirms the model; it must keep the probe under the speed cap
    near the patient on the planned sweep (409 or 422 with the reason otherwise)."""
    return gain_models.approve(db, app.store, model_id, body, by)


@router.get("/{model_id}/gains", response_class=FileResponse, responses={200: {"content": {"application/json": {}}}})
def get_gains_file(model_id: IdPath, db: SessionDep, _: GainReader, app: StateDep) -> FileResponse:
    """The ``sonospine.gains/1`` file the controller consumes."""
    model = gain_models.load(db, model_id)
    if model.gains_path is None:
        raise NotFound(f"gains file of model {model_id}", model.state.value)
    return FileResponse(app.store.path(model.gains_path), media_type="application/json")
