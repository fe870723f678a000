from __future__ import annotations

from fastapi.testclient import TestClient


def test_health_reports_the_database_and_schema(client: TestClient, admin: dict[str, str]) -> None:
    response = client.get("/api/v1/health/details", headers=admin)
    assert response.status_code == 200
    body = response.json()
    assert body["status"] == "ok" and body["schema_revision"] is not None


def test_the_open_liveness_probe_says_nothing_else(client: TestClient) -> None:
    response = client.get("/api/v1/health")
    assert response.status_code == 200 and response.json() == {"status": "ok"}
    assert client.get("/api/v1/health/details").status_code == 401
