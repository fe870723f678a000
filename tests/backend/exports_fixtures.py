"""A finished scan as the full scan job leaves it: a ``sonospine.report/1`` report and a coronal image."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
from PIL import Image

from backend.api.state import AppState
from backend.db.engine import session_scope
from backend.services import scans

# Every field the scan job writes (controller.scan.report.ScanReport validates it, as the exports do).
REPORT: dict[str, Any] = {
    "schema": "sonospine.report/1",
    "state": "done",
    "stop_reason": None,
    "force": {"target_n": 10.0, "rms_error_n": 0.2, "max_abs_error_n": 0.7},
    "tracking": {"lateral_rms_mm": 1.1, "detection_rate": 0.97},
    "frames": 2150,
    "durations": {"sweep_s": 72.0, "total_s": 96.0},
    "sweep": {"start_y_mm": -10.0, "end_y_mm": 420.0, "speed_mm_s": 6.0},
    "curves": [
        {
            "upper_mm": 40.0,
            "lower_mm": 190.0,
            "levels": ["T5", "T12"],
            "convex": "right",
            "spa_deg": 21.4,
            "cobb_estimate_deg": 28.7,
        },
        {
            "upper_mm": 190.0,
            "lower_mm": 300.0,
            "levels": ["T12", "L4"],
            "convex": "left",
            "spa_deg": 14.2,
            "cobb_estimate_deg": 19.9,
        },
    ],
    "max_cobb_estimate_deg": 28.7,
    "coronal": {
        "file": "coronal.png",
        "pixel_spacing_mm": [0.5, 0.5],
        "view": "posterior",
        "orientation": "cranial at the top; patient's right on the right",
    },
    "artifacts": {"coronal": "coronal.png", "telemetry": "telemetry.csv", "frames": "frames.ssf"},
}


def coronal_png(rows: int = 120, cols: int = 80, dpi: float | None = None) -> bytes:
    y, x = np.mgrid[0:rows, 0:cols]
    image = (128 + 100 * np.sin(y / 9.0) * np.exp(-(((x - cols / 2) / 12.0) ** 2))).astype(np.uint8)
    buffer = io.BytesIO()
    Image.fromarray(image, mode="L").save(buffer, format="PNG", dpi=(dpi, dpi) if dpi else None)
    return buffer.getvalue()


def finish_scan(
    state: AppState,
    scan_id: int,
    report: dict[str, Any] | None = None,
    png: bytes | None = None,
    reason: str | None = None,
) -> None:
    """Store what a finished scan job leaves behind, through the same services the supervisor uses; with
    ``reason``, the scan ends aborted with it."""
    png = coronal_png() if png is None else png
    stored = state.store.put(f"scans/{scan_id}/coronal.png", png)
    with session_scope(state.sessions) as db:
        db.execute(scans.update(scans.Scan).where(scans.Scan.id == scan_id).values(state=scans.ScanState.running))
        scans.register_artifact(
            db,
            scan_id,
            name="coronal.png",
            relpath=stored.relpath,
            media_type="image/png",
            size_bytes=stored.size_bytes,
            sha256=stored.sha256,
            complete=True,
        )
        scans.finish(db, scan_id, report=REPORT if report is None else report, reason=reason)
