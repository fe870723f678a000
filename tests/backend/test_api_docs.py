"""The API documentation is served from the package itself: the page, its script and Swagger UI's assets, with no
reference to another host (it works offline) and no inline script (a strict Content-Security-Policy holds); the
OpenAPI document it shows is for signed-in users and clients only."""

from __future__ import annotations

import re

from fastapi.testclient import TestClient


def test_docs_page_and_assets_come_from_this_server(client: TestClient, admin: dict[str, str]) -> None:
    page = client.get("/docs")
    assert page.status_code == 200 and page.headers["content-type"].startswith("text/html")
    sources = re.findall(r'(?:src|href)="([^"]+)"', page.text)
    assert sources and all(s.startswith("/") and not s.startswith("//") for s in sources), sources
    assert not re.search(r"<script>(?!</script>)|<script(?![^>]*src=)[^>]*>", page.text), "inline script"
    for source in sources:
        assert client.get(source).status_code == 200, source
    assert client.get("/openapi.json").status_code == 401  # the document needs a sign-in
    assert client.get("/openapi.json", headers=admin).json()["openapi"].startswith("3.")
    assert client.get("/redoc").status_code == 404  # ReDoc would load its script from a CDN: not offered
