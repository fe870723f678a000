"""Approving a gain model: a second person, an explicit confirmation, a model whose speed stays under the cap, and
an audit trail naming who fitted and who approved. Refusals change nothing."""

from __future__ import annotations

import functools
import json
from typing import Any

from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import GainModel, GainModelState, Role
from controller.impedance.expert import SimulatedExpert
from controller.impedance.fit import FitConfig, fit_gains
from controller.impedance.gains import GainRanges
from controller.impedance.gains_file import to_document
from tests.backend.conftest import Actor


@functools.cache
def _gains_document(damping_ratio: tuple[float, float]) -> bytes:
    """A model fitted from four simulated demonstrations with the damping rule's range ``damping_ratio``."""
    demos = SimulatedExpert(seed=0).demonstrations(4)
    fitted = fit_gains(demos, FitConfig(ranges=GainRanges(damping_ratio=damping_ratio)))
    return json.dumps(to_document(fitted), allow_nan=False).encode()


def _ready_model(state: AppState, fitted_by: Actor, damping_ratio: tuple[float, float] = (0.7, 1.5)) -> int:
    """A fitted (ready) model as the fitter leaves it, fitted by ``fitted_by``."""
    with state.sessions() as db:
        model = GainModel(
            name=f"back {damping_ratio}",
            demonstration_ids=[],
            components=4,
            state=GainModelState.ready,
            progress=1.0,
            created_by_id=fitted_by.user_id,
        )
        db.add(model)
        db.flush()
        stored = state.store.put(f"gain_models/{model.id}/gains.json", _gains_document(damping_ratio))
        model.gains_path, model.gains_sha256 = stored.relpath, stored.sha256
        db.commit()
        return model.id


def _approve(client: TestClient, model_id: int, who: Actor, body: Any = None) -> Any:
    return client.post(
        f"/api/v1/gain-models/{model_id}/approve",
        json={"confirm": True} if body is None else body,
        headers=who.headers,
    )


def _model(client: TestClient, model_id: int, who: Actor) -> dict[str, Any]:
    return client.get(f"/api/v1/gain-models/{model_id}", headers=who.headers).json()  # type: ignore[no-any-return]


def test_the_fitter_cannot_approve_and_a_second_person_must_confirm(
    client: TestClient, state: AppState, make_user: Any, admin: dict[str, str]
) -> None:
    fitter = make_user(Role.technician, username="tech-fitter")
    second = make_user(Role.technician, username="tech-second")
    model_id = _ready_model(state, fitter)

    own = _approve(client, model_id, fitter)
    assert own.status_code == 409, own.text
    assert own.json()["code"] == "second_person_required"
    assert "fitted by tech-fitter" in own.json()["detail"] and "second person" in own.json()["detail"]

    unconfirmed = _approve(client, model_id, second, body={})
    assert unconfirmed.status_code == 422 and "confirm" in unconfirmed.text
    declined = _approve(client, model_id, second, body={"confirm": False})
    assert declined.status_code == 422 and "confirm=False" in declined.text and "confirm=true" in declined.text
    stringly = _approve(client, model_id, second, body={"confirm": "yes"})
    assert stringly.status_code == 422
    assert _model(client, model_id, second)["approved"] is False  # nothing changed

    approved = _approve(client, model_id, second)
    assert approved.status_code == 200, approved.text
    assert approved.json()["approved"] is True and approved.json()["approved_by_id"] == second.user_id
    assert approved.json()["created_by_id"] == fitter.user_id
    again = _approve(client, model_id, make_user(Role.admin))
    assert again.status_code == 409 and "already approved" in again.json()["detail"]

    events = client.get(
        "/api/v1/audit",
        params={"resource": "gain_model", "resource_id": str(model_id), "action": "approve"},
        headers=admin,
    ).json()["items"]
    ok = [e for e in events if e["outcome"] == "ok"]
    assert len(ok) == 1 and ok[0]["username"] == "tech-second"
    detail = ok[0]["detail"]
    assert detail["fitted_by"] == "tech-fitter" and detail["fitted_by_id"] == fitter.user_id
    assert detail["approved_by"] == "tech-second" and detail["approved_by_id"] == second.user_id
    assert 0 < detail["peak_speed_mm_s"] <= detail["allowed_speed_mm_s"] < 10.0


def test_a_model_that_would_exceed_the_speed_cap_is_refused_with_its_speed_and_the_allowed_range(
    client: TestClient, state: AppState, make_user: Any
) -> None:
    fitter, second = make_user(Role.technician), make_user(Role.technician)
    model_id = _ready_model(state, fitter, damping_ratio=(0.3, 0.5))  # a fit allowed to be lightly damped
    refused = _approve(client, model_id, second)
    assert refused.status_code == 422, refused.text
    detail = refused.json()["detail"]
    assert detail.startswith("peak_probe_speed_mm_s=")
    speed = float(detail.split("=", 1)[1].split(" ", 1)[0])
    assert speed > 9.5
    assert "damping ratio 0.3" in detail and "allowed: 0–9.50 mm/s" in detail and "10.0 mm/s" in detail
    assert _model(client, model_id, second)["approved"] is False
