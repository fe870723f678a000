"""A robot's 3D Slicer stream (issue 12): off by default, enabled per robot, loopback only unless allowed; refused
values name the field, a change while the robot scans is refused, every change is audited, and the scan's worker
is given the setting as the fields of ``SlicerStreamConfig``."""

from __future__ import annotations

import json
from typing import Any

from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import DemonstrationSession, Role, SessionState, SubjectKind, User
from backend.services import scans
from controller.interop.slicer_stream import SlicerStreamConfig
from controller.worker.rig import RobotRecord
from tests.backend.conftest import Actor
from tests.backend.helpers import add_running_scan, create_scan

ROBOTS = "/api/v1/robots"
OFF = {
    "enabled": False,
    "allow_remote": False,
    "host": "127.0.0.1",
    "port": 18945,
    "image_device": "Image_Reference",
    "probe_device": "ProbeToReference",
    "state_device": "ScanState",
}


def _patch(client: TestClient, robot_id: int, stream: dict[str, Any], headers: dict[str, str]) -> Any:
    return client.patch(f"{ROBOTS}/{robot_id}", json={"slicer_stream": stream}, headers=headers)


def _stream(client: TestClient, robot_id: int, headers: dict[str, str]) -> dict[str, Any]:
    return dict(client.get(f"{ROBOTS}/{robot_id}", headers=headers).json()["slicer_stream"])


def test_a_robot_streams_only_once_enabled_and_keeps_its_own_setting(
    client: TestClient, seeded: dict[str, int], admin: dict[str, str]
) -> None:
    robot_id = seeded["robot"]
    assert _stream(client, robot_id, admin) == OFF, "a robot never set is off, with the config's defaults"
    on = _patch(client, robot_id, {"enabled": True, "port": 18950}, admin)
    assert on.status_code == 200, on.text
    assert on.json()["slicer_stream"] == {**OFF, "enabled": True, "port": 18950}

    created = client.post(
        ROBOTS, json={"name": "sim-2", "kind": "sim", "slicer_stream": {"enabled": True, "port": 18951}}, headers=admin
    )
    assert created.status_code == 201, created.text
    assert created.json()["slicer_stream"] == {**OFF, "enabled": True, "port": 18951}
    assert _stream(client, robot_id, admin)["port"] == 18950, "each robot keeps its own"

    off = _patch(client, robot_id, {"enabled": False, "port": 18950}, admin)
    assert off.json()["slicer_stream"] == {**OFF, "port": 18950}, "switched off, the port is remembered"
    remote = _patch(client, robot_id, {"enabled": True, "host": "0.0.0.0", "allow_remote": True}, admin)
    assert remote.status_code == 200 and remote.json()["slicer_stream"]["host"] == "0.0.0.0", remote.text


def test_refused_settings_name_the_field_the_value_and_what_is_allowed(
    client: TestClient, seeded: dict[str, int], admin: dict[str, str]
) -> None:
    robot_id = seeded["robot"]
    _patch(client, robot_id, {"enabled": True, "port": 18950}, admin)
    refused = {
        "slicer_stream.host: slicer stream host='10.1.2.3' is not a loopback address": {"host": "10.1.2.3"},
        "needs allow_remote=True (got '192.168.1.20')": {"enabled": True, "host": "192.168.1.20"},
        "slicer_stream.host: the stream listens on an IP address of this machine": {"host": "slicer.example.org"},
        "slicer_stream.port: a TCP port 1024–65535 (below 1024 needs root; the default is 18945) (got '80')": {
            "port": 80
        },
        "slicer_stream.port: a TCP port 1024–65535": {"port": 70000},
        "slicer_stream.image_device: String should have at most 20 characters": {"image_device": "I" * 21},
        "slicer_stream.probe_device: slicer stream probe_device='Sondeñññññññññññ': OpenIGTLink device names are "
        "1–20 bytes": {"probe_device": "Sonde" + "ñ" * 11},
        "slicer_stream.state_device: String should have at least 1 character": {"state_device": ""},
        "slicer_stream.colour: Extra inputs are not permitted": {"colour": "red"},
    }
    for says, stream in refused.items():
        response = _patch(client, robot_id, stream, admin)
        assert response.status_code == 422, (says, response.text)
        assert says in response.json()["detail"], response.text
    created = client.post(
        ROBOTS, json={"name": "sim-9", "kind": "sim", "slicer_stream": {"host": "10.1.2.3"}}, headers=admin
    )
    assert created.status_code == 422 and "slicer_stream.host" in created.json()["detail"], created.text
    assert _stream(client, robot_id, admin) == {**OFF, "enabled": True, "port": 18950}, "nothing was changed"
    assert client.get(ROBOTS, headers=admin).json()["total"] == 1, "nothing was created"


def test_two_robots_cannot_stream_on_one_port(
    client: TestClient, seeded: dict[str, int], admin: dict[str, str]
) -> None:
    assert _patch(client, seeded["robot"], {"enabled": True}, admin).status_code == 200
    other = client.post(ROBOTS, json={"name": "sim-2", "kind": "sim"}, headers=admin).json()["id"]
    taken = _patch(client, other, {"enabled": True}, admin)
    assert taken.status_code == 409 and "robot 'sim-1' streams to 3D Slicer on it" in taken.json()["detail"]
    assert _patch(client, other, {"enabled": False}, admin).status_code == 200, "off, it does not listen"
    assert _patch(client, other, {"enabled": True, "port": 18946}, admin).status_code == 200


def test_only_who_may_edit_robots_changes_it_and_never_while_it_scans(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    robot_id = seeded["robot"]
    for role in (Role.clinician, Role.integration):
        assert _patch(client, robot_id, {"enabled": True}, actors[role].headers).status_code == 403
    assert _patch(client, robot_id, {"enabled": True}, actors[Role.technician].headers).status_code == 200
    with state.sessions() as db:
        add_running_scan(db, seeded, actors[Role.admin].user_id)
    busy = _patch(client, robot_id, {"enabled": False}, actors[Role.admin].headers)
    assert busy.status_code == 409 and busy.json()["code"] == "robot_busy", busy.text
    assert _stream(client, robot_id, actors[Role.admin].headers)["enabled"] is True


def test_it_is_not_changed_while_the_robot_teaches(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    with state.sessions() as db:
        db.add(
            DemonstrationSession(
                robot_id=seeded["robot"],
                technician_id=actors[Role.technician].user_id,
                subject_kind=SubjectKind.phantom,
                phantom_name="parametric-back",
                state=SessionState.recording,
            )
        )
        db.commit()
    busy = _patch(client, seeded["robot"], {"enabled": True}, actors[Role.technician].headers)
    assert busy.status_code == 409 and busy.json()["code"] == "robot_busy", busy.text
    assert _stream(client, seeded["robot"], actors[Role.technician].headers)["enabled"] is False


def test_each_change_is_audited_with_what_it_was_and_what_it_became(
    client: TestClient, seeded: dict[str, int], admin: dict[str, str]
) -> None:
    _patch(client, seeded["robot"], {"enabled": True, "port": 18950}, admin)
    _patch(client, seeded["robot"], {"enabled": False, "port": 18950}, admin)
    query = {"resource": "robot", "action": "update"}
    entries = client.get("/api/v1/audit", params=query, headers=admin).json()["items"]
    changes = sorted((e["detail"]["slicer_stream"] for e in entries), key=lambda c: c["from"] is not None)
    assert changes == [
        {"from": None, "to": {**OFF, "enabled": True, "port": 18950}},
        {"from": {**OFF, "enabled": True, "port": 18950}, "to": {**OFF, "port": 18950}},
    ]
    assert all(e["resource_id"] == str(seeded["robot"]) and e["detail"]["fields"] == ["slicer_stream"] for e in entries)


def _worker_robot_params(client: TestClient, state: AppState, seeded: dict[str, int], actor: Actor) -> Any:
    scan_id = create_scan(client, seeded, actor.headers)
    with state.sessions() as db:
        clinician = db.get(User, actor.user_id)
        assert clinician is not None
        plan = scans.begin(db, scan_id, clinician, ceiling_n=state.settings.force_ceiling_n)
    return json.loads(json.dumps(plan.params["robot"]))  # as the worker receives it


def test_the_scans_worker_params_carry_the_stream_as_the_config_and_none_when_off(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor], admin: dict[str, str]
) -> None:
    clinician = actors[Role.clinician]
    never_set = _worker_robot_params(client, state, seeded, clinician)
    assert never_set["slicer_stream"] is None and RobotRecord.from_params(never_set).slicer_stream is None

    def robot(name: str, stream: dict[str, Any]) -> dict[str, int]:
        body = {"name": name, "kind": "sim", "slicer_stream": stream}
        created = client.post(ROBOTS, json=body, headers=admin)
        assert created.status_code == 201, created.text
        return {**seeded, "robot": created.json()["id"]}

    switched_off = _worker_robot_params(client, state, robot("sim-off", {"enabled": False, "port": 18960}), clinician)
    assert switched_off["slicer_stream"] is None, "a stream switched off is not given to the worker"

    on = {"enabled": True, "port": 18961, "image_device": "Image_Bay2"}
    params = _worker_robot_params(client, state, robot("sim-on", on), clinician)
    record = RobotRecord.from_params(params)
    assert record.slicer_stream == {**OFF, **on}
    config = SlicerStreamConfig(**record.slicer_stream)  # as the worker builds it: the same fields
    assert config == SlicerStreamConfig(enabled=True, port=18961, image_device="Image_Bay2")
