from __future__ import annotations

from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from backend.api.app import build_state, create_app
from tests.backend.conftest import make_settings

NORMAL = {"name": "normal", "bmi_min": 18.5, "bmi_max": 25.0, "target_force_n": 10.0}


def test_overlapping_ranges_are_refused_naming_both(client: TestClient, admin: dict[str, str]) -> None:
    assert client.post("/api/v1/presets", json=NORMAL, headers=admin).status_code == 201
    response = client.post(
        "/api/v1/presets",
        json={"name": "heavy", "bmi_min": 24.0, "bmi_max": 30.0, "target_force_n": 14.0},
        headers=admin,
    )
    assert response.status_code == 409
    body = response.json()
    assert body["code"] == "preset_overlap"
    assert "'heavy' covers BMI 24–30, which overlaps 'normal' (18.5–25)" in body["detail"]


def test_adjacent_ranges_do_not_overlap(client: TestClient, admin: dict[str, str]) -> None:
    client.post("/api/v1/presets", json=NORMAL, headers=admin)
    touching = {"name": "heavy", "bmi_min": 25.0, "bmi_max": 30.0, "target_force_n": 14.0}
    assert client.post("/api/v1/presets", json=touching, headers=admin).status_code == 201


def test_update_into_an_overlap_is_refused(client: TestClient, admin: dict[str, str]) -> None:
    client.post("/api/v1/presets", json=NORMAL, headers=admin)
    heavy = client.post(
        "/api/v1/presets",
        json={"name": "heavy", "bmi_min": 25.0, "bmi_max": 30.0, "target_force_n": 14.0},
        headers=admin,
    ).json()
    response = client.patch(f"/api/v1/presets/{heavy['id']}", json={"bmi_min": 20.0}, headers=admin)
    assert response.status_code == 409
    assert client.get(f"/api/v1/presets/{heavy['id']}", headers=admin).json()["bmi_min"] == 25.0


@pytest.mark.parametrize("force", [30.5, 100.0, 0.0, -1.0])
def test_force_outside_the_hard_ceiling_is_refused(client: TestClient, admin: dict[str, str], force: float) -> None:
    response = client.post("/api/v1/presets", json={**NORMAL, "target_force_n": force}, headers=admin)
    assert response.status_code == 422
    assert "target_force_n" in response.json()["detail"]


def test_force_above_a_lowered_ceiling_is_refused(database_url: str, tmp_path: Path) -> None:
    settings = make_settings(database_url, tmp_path).model_copy(update={"force_ceiling_n": 12.0})
    state = build_state(settings)
    from backend.db.tables import Role, User
    from tests.backend.conftest import PASSWORD_HASH, signed_in_headers

    with state.sessions() as db:
        user = User(username="tech", role=Role.technician, password_hash=PASSWORD_HASH)
        db.add(user)
        db.commit()
    headers = signed_in_headers(state, user)
    with TestClient(create_app(state=state)) as client:
        response = client.post("/api/v1/presets", json={**NORMAL, "target_force_n": 15.0}, headers=headers)
        assert response.status_code == 422
        assert response.json()["code"] == "force_above_ceiling"
        assert "ceiling is 12 N" in response.json()["detail"]
        assert (
            client.post("/api/v1/presets", json={**NORMAL, "target_force_n": 12.0}, headers=headers).status_code == 201
        )
    state.engine.dispose()


def test_unordered_range_is_refused(client: TestClient, admin: dict[str, str]) -> None:
    response = client.post("/api/v1/presets", json={**NORMAL, "bmi_min": 25.0, "bmi_max": 18.5}, headers=admin)
    assert response.status_code == 422
    assert "bmi_min=25 must be below bmi_max=18.5" in response.json()["detail"]


def test_a_preset_used_by_a_scan_cannot_be_deleted(
    client: TestClient, admin: dict[str, str], seeded: dict[str, int]
) -> None:
    scan = client.post(
        "/api/v1/scans",
        json={"patient_id": seeded["patient"], "robot_id": seeded["robot"], "preset_id": seeded["preset"]},
        headers=admin,
    )
    assert scan.status_code == 201, scan.text
    response = client.delete(f"/api/v1/presets/{seeded['preset']}", headers=admin)
    assert response.status_code == 409 and "used by 1 scan" in response.json()["detail"]


def test_the_ceiling_is_the_safety_layers() -> None:
    """The backend keeps its own copy (importing controller.safety would compile its filter at every CLI start)."""
    from backend.settings import HARD_FORCE_CEILING_N
    from controller.safety.config import HARD_FORCE_CEILING_N as SAFETY_CEILING_N

    assert HARD_FORCE_CEILING_N == SAFETY_CEILING_N == 30.0
