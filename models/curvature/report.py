"""The imaging part of a scan's ``report.json`` (schema ``sonospine.report/1``).

:func:`imaging_report` gives the fields this package owns; the scan side adds its own (force and tracking
summaries, frames, durations, safety events, its artifacts) and :func:`build_report` merges the two::

    report = build_report(imaging_report(curvature, coronal_png), scan_fields)

Fields (angles in degrees, magnitudes; the side is in ``convex``; positions in mm along the patient frame's cranial
axis y, the frame the tracked poses are in)::

    "curves": [{"upper_mm", "lower_mm", "levels": ["T5", "T12"] | null, "convex": "left" | "right",
                "spa_deg", "cobb_estimate_deg" (null if no vertebral tilt could be measured),
                "spa_source": "tips" | "line",
                "cobb_equivalent": {"deg", "ci95_deg": [low, high], "category", "categories_in_interval",
                                    "model"}}, ...]            # top to bottom (models.curvature.cobb_equivalent)
    "max_cobb_estimate_deg": float | null,
    "coronal": {"file": "coronal.png", "pixel_spacing_mm": [row, col], "view": "posterior", ...},
    "artifacts": {"coronal_png": "coronal.png", ...},
    "imaging": {"levels_identified": bool, "level_method": "count" | ..., "notes": [...], "seconds": {...}},
    "coverage": {...}                                           # models.curvature.coverage
"""

from __future__ import annotations

from typing import Any

from models.curvature.cobb_equivalent import cobb_equivalent
from models.curvature.measure import CurvatureResult, MeasuredCurve
from models.reconstruction.coronal import CoronalImage
from models.reconstruction.render import RenderedImage

REPORT_SCHEMA = "sonospine.report/1"


def imaging_report(
    curvature: CurvatureResult,
    coronal: CoronalImage,
    picture: RenderedImage,
    *,
    coronal_file: str = "coronal.png",
    extra_artifacts: dict[str, str] | None = None,
    seconds: dict[str, float] | None = None,
) -> dict[str, Any]:
    """The report fields owned by imaging, for ``curvature`` measured on ``coronal`` and saved as ``picture``."""

    def r(value: float | None) -> float | None:
        return None if value is None else round(abs(float(value)), 1)

    curves = [curve_fields(c) for c in curvature.curves]
    spacing = round(picture.pixel_spacing_mm, 6)
    return {
        "curves": curves,
        "max_cobb_estimate_deg": r(curvature.max_cobb_deg),
        "coronal": {
            "file": coronal_file,
            "pixel_spacing_mm": [spacing, spacing],
            "view": picture.view,
            "orientation": "cranial at the top; patient's right on the "
            + ("right" if picture.view == "posterior" else "left"),
            "projection": coronal.to_json(),
        },
        "artifacts": {"coronal_png": coronal_file, **(extra_artifacts or {})},
        "imaging": {
            "levels_identified": curvature.levels_identified,
            "level_method": curvature.level_method,
            "notes": list(curvature.notes),
            "seconds": {k: round(v, 3) for k, v in (seconds or {}).items()},
        },
    }


def curve_fields(curve: MeasuredCurve, *, with_equivalent: bool = True) -> dict[str, Any]:
    """One curve of the report: positions, levels, angles (magnitudes, 0.1°) and its Cobb-equivalent."""

    def r(value: float | None) -> float | None:
        return None if value is None else round(abs(float(value)), 1)

    fields: dict[str, Any] = {
        "upper_mm": round(curve.upper_mm, 1),
        "lower_mm": round(curve.lower_mm, 1),
        "levels": curve.levels,
        "convex": curve.convex,
        "spa_deg": r(curve.spa_deg),
        "cobb_estimate_deg": r(curve.cobb_deg),
        "spa_source": curve.spa_source,
    }
    if with_equivalent:
        tilts = None if curve.cobb_deg is None else abs(curve.cobb_deg)
        fields["cobb_equivalent"] = cobb_equivalent(abs(curve.spa_deg), tilts).to_json()
    return fields


def build_report(imaging: dict[str, Any], scan: dict[str, Any]) -> dict[str, Any]:
    """Merge the imaging fields with the scan side's (``force``, ``tracking``, ``frames``, ``durations``, safety
    events, ...) into one ``sonospine.report/1`` document; ``artifacts`` of both are combined, other keys must not
    clash."""
    clash = (set(imaging) & set(scan)) - {"artifacts"}
    if clash:
        raise ValueError(f"report fields {sorted(clash)} are given by both imaging and the scan; each has one owner")
    artifacts = {**scan.get("artifacts", {}), **imaging.get("artifacts", {})}
    return {"schema": REPORT_SCHEMA, **scan, **imaging, "artifacts": artifacts}
