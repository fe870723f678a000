"""Bad input is refused at the request with a message that names the limit, and changes nothing: one force/BMI
range for every layer, physical bounds on demonstrations and calibrations, xArm addresses inside the site's
private networks, and no oracle on which patient ids exist."""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient
from pydantic import ValidationError

from backend.api.state import AppState
from backend.db.tables import Role
from controller import limits
from controller.impedance.demonstration import to_document
from controller.impedance.expert import SimulatedExpert
from tests.backend.conftest import PATIENT, Actor
from tests.backend.exports_fixtures import finish_scan
from tests.backend.helpers import create_scan

# --- one definition of the force and BMI ranges ---------------------------------------------------------------


def _bounds(annotated: Any) -> tuple[float, float]:
    meta = {type(m).__name__: m for m in annotated.__metadata__[0].metadata}
    return meta["Ge"].ge, meta["Le"].le


def test_every_layer_uses_the_one_definition_of_force_and_bmi() -> None:
    import inspect

    from backend.schemas import patients, presets
    from backend.settings import Settings
    from cli.scan import scan as scan_command
    from controller.scan import plan

    assert plan.FORCE_RANGE_N is limits.FORCE_RANGE_N and plan.BMI_RANGE is limits.BMI_RANGE  # the worker
    assert patients.BMI_RANGE is limits.BMI_RANGE  # the patient record
    assert _bounds(presets.ForceN) == limits.FORCE_RANGE_N  # the API: scans and presets
    assert _bounds(presets.BmiBound) == limits.BMI_RANGE
    ceiling = Settings.model_fields["force_ceiling_n"]
    assert ceiling.default == limits.SCAN_FORCE_N.high
    options = {name: p.default for name, p in inspect.signature(scan_command).parameters.items()}  # the CLI
    assert (options["force"].min, options["force"].max) == limits.FORCE_RANGE_N
    assert (options["bmi"].min, options["bmi"].max) == limits.BMI_RANGE
    presets_cover = plan.DEFAULT_FORCE_PRESETS[0][0], plan.DEFAULT_FORCE_PRESETS[-1][1]
    assert presets_cover == limits.BMI_RANGE  # the CLI's default presets cover every BMI a patient may have
    assert all(force in limits.SCAN_FORCE_N for *_, force in plan.DEFAULT_FORCE_PRESETS)


def test_the_range_stays_below_the_safety_stop() -> None:
    from controller.safety.config import ForceLimits

    assert limits.SCAN_FORCE_N.high < ForceLimits().stop_n  # a target leaves the controller room before the stop
    assert ForceLimits().stop_n >= limits.DEMO_MAX_FORCE_N


def test_a_force_outside_the_range_is_refused_at_the_request(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    clinician, tech = actors[Role.clinician].headers, actors[Role.technician].headers
    for force in (1.0, 25.0, 30.0):
        scan = client.post(
            "/api/v1/scans",
            json={"patient_id": seeded["patient"], "robot_id": seeded["robot"], "target_force_n": force},
            headers=clinician,
        )
        assert scan.status_code == 422 and "target_force_n" in scan.json()["detail"], scan.text
        preset = client.post(
            "/api/v1/presets",
            json={"name": f"p{force}", "bmi_min": 40.0, "bmi_max": 45.0, "target_force_n": force},
            headers=tech,
        )
        assert preset.status_code == 422, preset.text
    assert client.get("/api/v1/scans", headers=clinician).json()["total"] == 0
    assert client.get("/api/v1/presets", headers=tech).json()["total"] == 1  # only the fixture's
    for bmi_range in ((5.0, 18.5), (60.0, 80.0)):
        wide = client.post(
            "/api/v1/presets",
            json={"name": "wide", "bmi_min": bmi_range[0], "bmi_max": bmi_range[1], "target_force_n": 10.0},
            headers=tech,
        )
        assert wide.status_code == 422


def test_the_ceiling_may_only_lower_the_range() -> None:
    from backend.settings import Settings

    with pytest.raises(ValidationError, match="force_ceiling_n"):
        Settings(force_ceiling_n=25.0)
    assert Settings(force_ceiling_n=12.0).force_ceiling_n == 12.0


def test_the_cli_refuses_a_bad_force_before_anything_runs(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from cli.app import app

    for args in (["--force", "25"], ["--bmi", "80"]):
        result = CliRunner().invoke(app, ["scan", *args, "--out", str(tmp_path / "scan")])
        assert result.exit_code == 2 and not (tmp_path / "scan").exists(), result.output
        assert "less than or equal to" in result.output  # click names the bound


def test_the_worker_plan_refuses_the_same_values(tmp_path: Path) -> None:
    from controller.scan.plan import ScanPlan, ScanPlanError

    with pytest.raises(ScanPlanError, match=r"2\.0–20\.0 N"):
        ScanPlan(target_force_n=25.0)


# --- demonstrations -------------------------------------------------------------------------------------------


@pytest.fixture
def session_id(client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]) -> int:
    body = {"robot_id": seeded["robot"], "subject_kind": "phantom", "phantom_name": "parametric-back"}
    response = client.post("/api/v1/demonstrations/sessions", json=body, headers=actors[Role.technician].headers)
    assert response.status_code == 201, response.text
    return int(response.json()["id"])


def _demo() -> dict[str, Any]:
    return to_document(SimulatedExpert(seed=1).demonstration(0))


def _scaled(doc: dict[str, Any], field: str, factor: float) -> dict[str, Any]:
    doc = copy.deepcopy(doc)
    doc["samples"][field] = [[v * factor for v in row] for row in doc["samples"][field]]
    return doc


@pytest.mark.parametrize(
    ("change", "limit"),
    [
        (lambda d: _scaled(d, "wrench_world", 25.0), "within 25 N"),  # ~250 N
        (lambda d: _scaled(d, "p_world_probe_m", 1000.0), "within 1 m"),  # positions ×1000
        (lambda d: _scaled(d, "v_world_probe_m_s", 100.0), "within 0.5 m/s"),
        (lambda d: {**d, "provenance": {**d["provenance"], "notes": "n" * 5000}}, "at most 1000 characters"),
    ],
)
def test_a_demonstration_outside_physical_bounds_is_refused(
    client: TestClient, session_id: int, actors: dict[Role, Actor], change: Any, limit: str
) -> None:
    tech = actors[Role.technician].headers
    url = f"/api/v1/demonstrations/sessions/{session_id}/demonstrations"
    response = client.post(url, json=change(_demo()), headers=tech)
    assert response.status_code == 422 and limit in response.json()["detail"], response.text
    assert client.get(url, headers=tech).json() == []  # nothing stored


def test_too_many_samples_or_too_long_is_refused(
    client: TestClient, session_id: int, actors: dict[Role, Actor]
) -> None:
    tech = actors[Role.technician].headers
    url = f"/api/v1/demonstrations/sessions/{session_id}/demonstrations"
    doc = _demo()
    n = limits.DEMO_MAX_SAMPLES + 1
    long = copy.deepcopy(doc)
    long["samples"] = {k: [v[0]] * n for k, v in doc["samples"].items()}
    long["samples"]["time_s"] = [i * 0.05 for i in range(n)]
    response = client.post(url, json=long, headers=tech)
    assert response.status_code == 422 and "6001" in response.json()["detail"], response.text[:300]
    stretched = copy.deepcopy(doc)
    stretched["samples"]["time_s"] = [t * 100 for t in doc["samples"]["time_s"]]
    response = client.post(url, json=stretched, headers=tech)
    assert response.status_code == 422 and "at most 300 s" in response.json()["detail"]


def test_the_3d_views_recordings_are_bounded_too(state: AppState, session_id: int) -> None:
    from backend.errors import InvalidInput
    from backend.services import demonstrations

    with pytest.raises(InvalidInput, match="within 25 N"):
        demonstrations.parse(_scaled(_demo(), "wrench_world", 25.0))
    assert demonstrations.parse(_demo()).n_samples > 100


# --- patients behind a teach session ----------------------------------------------------------------------------


def test_teach_sessions_do_not_tell_which_patients_exist(
    client: TestClient, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    tech = actors[Role.technician].headers
    body = {"robot_id": seeded["robot"], "subject_kind": "patient"}
    unknown = client.post(
        "/api/v1/demonstrations/sessions", json={**body, "patient_id": 999, "patient_mrn": "X"}, headers=tech
    )
    wrong = client.post(
        "/api/v1/demonstrations/sessions",
        json={**body, "patient_id": seeded["patient"], "patient_mrn": "X"},
        headers=tech,
    )
    assert unknown.status_code == wrong.status_code == 422
    assert unknown.json() == wrong.json()  # the same answer: nothing learned about patient 999 or the real one
    missing_mrn = client.post("/api/v1/demonstrations/sessions", json={**body, "patient_id": 999}, headers=tech)
    assert missing_mrn.status_code == 422  # two identifiers, always
    right = client.post(
        "/api/v1/demonstrations/sessions",
        json={**body, "patient_id": seeded["patient"], "patient_mrn": PATIENT["mrn"]},
        headers=tech,
    )
    assert right.status_code == 201, right.text


# --- robots: calibration and address ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("calibration", "limit"),
    [
        ({"ft_bias": [1e300, 0, 0, 0, 0, 0]}, "at most 50 N"),
        ({"ft_bias": [0, 0, 0, 0, 0, 9.0]}, "5 N·m"),
        ({"T_flange_probe": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 1e300], [0, 0, 0, 1]]}, "at most 0.5 m"),
        ({"T_flange_probe": [[2, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.1], [0, 0, 0, 1]]}, "not a rotation"),
        ({"probe_mass_kg": 1e300}, "less than or equal to 5"),
    ],
)
def test_a_calibration_outside_physical_bounds_is_refused(
    client: TestClient, admin: dict[str, str], calibration: dict[str, Any], limit: str
) -> None:
    response = client.post(
        "/api/v1/robots", json={"name": "s", "kind": "sim", "calibration": calibration}, headers=admin
    )
    assert response.status_code == 422 and limit in response.json()["detail"], response.text
    assert client.get("/api/v1/robots", headers=admin).json()["total"] == 0


@pytest.mark.parametrize(
    ("address", "why"),
    [
        ("169.254.169.254", "outside the robot networks"),  # the cloud metadata service
        ("127.0.0.1", "outside the robot networks"),
        ("8.8.8.8", "outside the robot networks"),
        ("xarm.example.com", "host names are not accepted"),
    ],
)
def test_an_xarm_address_must_lie_in_the_sites_private_networks(
    client: TestClient, admin: dict[str, str], address: str, why: str
) -> None:
    response = client.post("/api/v1/robots", json={"name": "bay", "kind": "xarm", "address": address}, headers=admin)
    assert response.status_code == 422 and why in response.json()["detail"], response.text
    assert "10.0.0.0/8" in response.json()["detail"]  # it says what is allowed
    ok = client.post("/api/v1/robots", json={"name": "bay", "kind": "xarm", "address": "192.168.1.185"}, headers=admin)
    assert ok.status_code == 201
    moved = client.patch(f"/api/v1/robots/{ok.json()['id']}", json={"address": address}, headers=admin)
    assert (
        moved.status_code == 422
        and client.get(f"/api/v1/robots/{ok.json()['id']}", headers=admin).json()["address"] == "192.168.1.185"
    )


def test_the_allowed_networks_are_private_ones() -> None:
    from backend.settings import Settings

    assert Settings(xarm_networks=["10.20.0.0/16"]).xarm_networks[0].prefixlen == 16
    for network in ("169.254.0.0/16", "0.0.0.0/0", "127.0.0.0/8", "8.8.8.0/24"):
        with pytest.raises(ValidationError, match="xarm_networks"):
            Settings(xarm_networks=[network])


# --- links in exports ---------------------------------------------------------------------------------------


def test_export_links_use_the_configured_public_url_not_the_host_header(
    client: TestClient, state: AppState, seeded: dict[str, int], actors: dict[Role, Actor]
) -> None:
    scan_id = create_scan(client, seeded, actors[Role.clinician].headers)
    finish_scan(state, scan_id)
    response = client.get(
        f"/api/v1/fhir/DiagnosticReport/{scan_id}",
        headers={**actors[Role.integration].headers, "Host": "evil.example.com"},
    )
    assert response.status_code == 200, response.text
    url = response.json()["presentedForm"][0]["url"]
    assert url == f"{state.settings.public_url}/api/v1/scans/{scan_id}/coronal.png" and "evil" not in url
