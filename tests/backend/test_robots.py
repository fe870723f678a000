from __future__ import annotations

from fastapi.testclient import TestClient


def test_sim_and_xarm_robots(client: TestClient, admin: dict[str, str]) -> None:
    sim = client.post("/api/v1/robots", json={"name": "sim-1", "kind": "sim"}, headers=admin)
    assert sim.status_code == 201 and sim.json()["activity"] == "idle"
    xarm = client.post(
        "/api/v1/robots",
        json={
            "name": "bay-2",
            "kind": "xarm",
            "address": "192.168.1.185",
            "calibration": {"ft_bias": [0.1, 0, 0, 0, 0, 0], "probe_mass_kg": 0.35},
        },
        headers=admin,
    )
    assert xarm.status_code == 201, xarm.text
    assert xarm.json()["calibration"]["probe_mass_kg"] == 0.35
    assert client.get("/api/v1/robots", headers=admin).json()["total"] == 2


def test_robot_address_rules(client: TestClient, admin: dict[str, str]) -> None:
    no_address = client.post("/api/v1/robots", json={"name": "x", "kind": "xarm"}, headers=admin)
    assert no_address.status_code == 422 and "needs its address" in no_address.json()["detail"]
    sim_address = client.post("/api/v1/robots", json={"name": "s", "kind": "sim", "address": "10.0.0.1"}, headers=admin)
    assert sim_address.status_code == 422
    bad_kind = client.post("/api/v1/robots", json={"name": "s", "kind": "ur5"}, headers=admin)
    assert bad_kind.status_code == 422 and "kind" in bad_kind.json()["detail"]


def test_calibration_must_be_a_rigid_transform_shape(client: TestClient, admin: dict[str, str]) -> None:
    bad = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.1], [0, 0, 1, 1]]
    response = client.post(
        "/api/v1/robots", json={"name": "s", "kind": "sim", "calibration": {"T_flange_probe": bad}}, headers=admin
    )
    assert response.status_code == 422 and "last row" in response.json()["detail"]


def test_duplicate_robot_names(client: TestClient, admin: dict[str, str]) -> None:
    client.post("/api/v1/robots", json={"name": "sim-1", "kind": "sim"}, headers=admin)
    response = client.post("/api/v1/robots", json={"name": "sim-1", "kind": "sim"}, headers=admin)
    assert response.status_code == 409


def test_stopping_an_idle_robot_is_accepted(client: TestClient, admin: dict[str, str]) -> None:
    robot = client.post("/api/v1/robots", json={"name": "sim-1", "kind": "sim"}, headers=admin).json()
    response = client.post(f"/api/v1/robots/{robot['id']}/stop", headers=admin)
    assert response.status_code == 202
    assert response.json()["stopped_scan_id"] is None and "idle" in response.json()["message"]
