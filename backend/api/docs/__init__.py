"""The API documentation (Swagger UI) served from the installed package, never from a CDN.

The assets come from the pinned ``swagger-ui-bundle-v2`` wheel (Swagger UI 5, Apache-2.0, its licence in the
wheel's metadata); the page and its start-up script are files beside this module, so ``/docs`` works on a machine
without internet access and needs no inline script (a strict Content-Security-Policy holds).
"""

from __future__ import annotations

from pathlib import Path

from fastapi import FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

HERE = Path(__file__).parent
DOCS_URL = "/docs"


def assets_dir() -> Path:
    import swagger_ui_bundle  # the pinned swagger-ui-bundle-v2 distribution

    return Path(swagger_ui_bundle.swagger_ui_path)


def install(app: FastAPI) -> None:
    app.mount(f"{DOCS_URL}/assets", StaticFiles(directory=assets_dir()), name="docs-assets")

    @app.get(DOCS_URL, include_in_schema=False, response_class=FileResponse)
    async def docs() -> FileResponse:
        return FileResponse(HERE / "index.html", media_type="text/html", headers={"Cache-Control": "no-cache"})

    @app.get(f"{DOCS_URL}/init.js", include_in_schema=False, response_class=FileResponse)
    async def docs_init() -> FileResponse:
        return FileResponse(HERE / "init.js", media_type="text/javascript")
