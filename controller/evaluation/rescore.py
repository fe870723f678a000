"""Score a population run's finished scans again, without scanning: ``sonospine eval rescore RUN --out OUT``.

What a result's scoring reads is all kept beside it: the report's curves and region (``report.json``), the measured
spinous-process tips (``curvature.json``) and the spec (``result.json``), from which the phantom, and so its truth,
is rebuilt exactly (``models.phantom.build_phantom`` is deterministic; ``load_phantom`` relies on it). The world
places the patient at its default origin (``controller.world.config.PATIENT_ORIGIN_WORLD_M``, a fixed translation, which
the population's scans use), so the
scan frame's pose in the report gives ``T_scan_patient`` as in the scan itself.

Only the scoring changes with a rescore; the measurement does not (its raw tilts before cleaning and the coronal
image are not kept), so a change to :mod:`models.curvature` needs the scans to be run again.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from controller.evaluation.phantom_scan import scored_fields

RESULT_FILE = "result.json"


def T_scan_patient_from_report(
    report: dict[str, Any], patient_origin_world_m: tuple[float, float, float]
) -> np.ndarray:
    """(4, 4) P in the report's scan frame S [m]; identity for a report without a region (as the scan scores it)."""
    region = report.get("region")
    if not region:
        return np.eye(4)
    T_world_patient = np.eye(4)
    T_world_patient[:3, 3] = patient_origin_world_m
    return np.asarray(np.linalg.inv(np.asarray(region["T_world_scan"], dtype=float)) @ T_world_patient)


def _read(folder: Path, name: str) -> dict[str, Any]:
    path = folder / name
    return json.loads(path.read_text()) if path.is_file() else {}


def rescore_result(folder: Path) -> dict[str, Any]:
    """The ``result.json`` in ``folder`` scored again from the files beside it (see the module docstring)."""
    from controller.world.config import PATIENT_ORIGIN_WORLD_M
    from models.phantom import build_phantom, parse_spec

    result = _read(folder, RESULT_FILE)
    report, curvature = _read(folder, "report.json"), _read(folder, "curvature.json")
    truth = build_phantom(parse_spec(result["spec"])).truth.to_json()
    T = T_scan_patient_from_report(report, PATIENT_ORIGIN_WORLD_M)
    return {**result, **scored_fields(truth, report, curvature, T)}


def rescore_run(run: Path, out: Path) -> list[dict[str, Any]]:
    """Every finished result of the population run ``run`` scored again into ``out/phantoms/NAME/result.json``
    (``run`` itself is only read); returns the new results in index order."""
    results = []
    for path in sorted((run / "phantoms").glob(f"*/{RESULT_FILE}")):
        result = rescore_result(path.parent)
        folder = out / "phantoms" / path.parent.name
        folder.mkdir(parents=True, exist_ok=True)
        (folder / RESULT_FILE).write_text(json.dumps(result, indent=2) + "\n")
        results.append(result)
    return sorted(results, key=lambda r: int(r["index"]))
