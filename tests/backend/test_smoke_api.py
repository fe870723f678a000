from __future__ import annotations

from fastapi.testclient import TestClient


def test_health_reports_the_database_and_schema(client: TestClient) -> None:
    response = client.get("/api/v1/health")
    assert response.status_code == 200
    body = response.json()
    assert body["status"] == "ok" and body["schema_revision"] is not None
