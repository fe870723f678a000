"""The PDF report of an ended scan: the measured angles and end levels for a measured scan, a plain statement
and the job's metrics for one that measures no curvature, and no report while the scan is still running."""

from __future__ import annotations

import re
import zlib

import pytest
from fastapi.testclient import TestClient

from backend.api.state import AppState
from backend.db.tables import Role
from tests.backend.conftest import Actor
from tests.backend.exports_fixtures import finish_scan
from tests.backend.helpers import create_scan

_STRING = rb"\(((?:\\.|[^\\)])*)\)"


def pdf_text(data: bytes) -> str:
    """The text drawn on the page. matplotlib writes each string as ``[(a) k (b) ...] TJ`` (kerned) or ``(...) Tj``
    in Flate-compressed content streams; the strings of one operator make one run of text."""
    runs = []
    for stream in re.findall(rb"stream\r?\n(.*?)\r?\nendstream", data, flags=re.S):
        try:
            # decompressobj, not decompress: when the compressed bytes end in b"\r", the pattern above takes that
            # byte as part of the line break before "endstream"; the stream's data is complete all the same.
            content = zlib.decompressobj().decompress(stream)
        except zlib.error:
            continue
        for op in re.findall(rb"\[((?:[^\]\\]|\\.)*)\]\s*TJ|(" + _STRING + rb")\s*Tj", content, flags=re.S):
            body = op[0] or op[1]
            runs.append(b"".join(re.findall(_STRING, body)).decode("latin-1"))
    return " ".join(runs).replace("\\(", "(").replace("\\)", ")")


@pytest.fixture
def clinician(actors: dict[Role, Actor]) -> dict[str, str]:
    return actors[Role.clinician].headers


def test_a_measured_scan_reports_its_curves(
    client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan_id = create_scan(client, seeded, clinician)
    finish_scan(state, scan_id)
    response = client.get(f"/api/v1/scans/{scan_id}/export/pdf", headers=clinician)
    assert response.status_code == 200, response.text
    assert response.headers["content-type"] == "application/pdf"
    assert response.content.startswith(b"%PDF-")
    text = pdf_text(response.content)
    assert "Largest Cobb estimate: 28.7" in text
    assert "Curve 1: T5" in text and "SPA 21.4" in text and "Cobb estimate 19.9" in text and "RMS 0.20 N" in text
    assert "MRN MRN-0001" in text


def test_a_board_scan_says_it_measured_no_curvature(
    client: TestClient, state: AppState, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan_id = create_scan(client, seeded, clinician)
    finish_scan(state, scan_id, report={"force_error_contact_max_n": 0.0007, "completed": True, "qp_failures": 0})
    response = client.get(f"/api/v1/scans/{scan_id}/export/pdf", headers=clinician)
    assert response.status_code == 200, response.text
    text = pdf_text(response.content)
    assert "measures no curvature" in text and "force error contact max n: 0.0007" in text
    assert "Cobb estimate" not in text


def test_no_pdf_before_the_scan_has_ended(
    client: TestClient, seeded: dict[str, int], clinician: dict[str, str]
) -> None:
    scan_id = create_scan(client, seeded, clinician)
    response = client.get(f"/api/v1/scans/{scan_id}/export/pdf", headers=clinician)
    assert response.status_code == 409
    assert "queued" in response.json()["detail"]
