from __future__ import annotations

from fastapi import APIRouter, Response

from backend.api.deps import IdPath, Limit, Offset, PresetEditor, PresetReader, SessionDep, StateDep
from backend.schemas.common import Page
from backend.schemas.presets import PresetCreate, PresetPublic, PresetUpdate
from backend.services import presets

router = APIRouter(prefix="/presets", tags=["presets"])


@router.get("", response_model=Page[PresetPublic])
def list_presets(db: SessionDep, _: PresetReader, limit: Limit = 100, offset: Offset = 0) -> Page[PresetPublic]:
    return presets.list_presets(db, limit=limit, offset=offset)


@router.post("", response_model=PresetPublic, status_code=201)
def create_preset(body: PresetCreate, db: SessionDep, by: PresetEditor, state: StateDep) -> PresetPublic:
    return presets.create(db, body, by, ceiling_n=state.settings.force_ceiling_n)


@router.get("/{preset_id}", response_model=PresetPublic)
def get_preset(preset_id: IdPath, db: SessionDep, _: PresetReader) -> PresetPublic:
    return PresetPublic.model_validate(presets.load(db, preset_id))


@router.patch("/{preset_id}", response_model=PresetPublic)
def update_preset(
    preset_id: IdPath, body: PresetUpdate, db: SessionDep, by: PresetEditor, state: StateDep
) -> PresetPublic:
    return presets.update(db, preset_id, body, by, ceiling_n=state.settings.force_ceiling_n)


@router.delete("/{preset_id}", status_code=204)
def delete_preset(preset_id: IdPath, db: SessionDep, by: PresetEditor) -> Response:
    presets.delete(db, preset_id, by)
    return Response(status_code=204)
