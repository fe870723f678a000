"""Automatic curvature measurement: spinous-process angle (SPA) and Cobb estimate of every curve.

- :mod:`~models.curvature.spinous` — the spinous-process line and tips from detections and probe poses;
- :mod:`~models.curvature.vertebrae` — posterior arches in the coronal image and each vertebra's tilt (symmetry);
- :mod:`~models.curvature.curves` — curves between the extremes of the tilt (end vertebrae);
- :mod:`~models.curvature.levels` — arch ↔ tip association and level names;
- :mod:`~models.curvature.measure` — all of it: ``measure_curvature(tracking, coronal) -> CurvatureResult``;
- :mod:`~models.curvature.report` — the imaging fields of ``report.json`` (``sonospine.report/1``);
- :mod:`~models.curvature.imaging` — the end-of-scan job: frames directory → files + report fields.

Use::

    outcome = analyse_directory(scan_dir / "frames", scan_dir)    # coronal.png, curvature.json, ...
    report = build_report(outcome.report, scan_fields)            # the scan side adds force, tracking, ...
"""

from models.curvature.imaging import ImagingConfig, ImagingOutcome, analyse_directory, analyse_reconstruction
from models.curvature.measure import (
    CURVATURE_SCHEMA,
    CurvatureConfig,
    CurvatureResult,
    MeasuredCurve,
    MeasuredVertebra,
    measure_curvature,
)
from models.curvature.report import REPORT_SCHEMA, build_report, imaging_report

__all__ = [
    "CURVATURE_SCHEMA",
    "REPORT_SCHEMA",
    "CurvatureConfig",
    "CurvatureResult",
    "ImagingConfig",
    "ImagingOutcome",
    "MeasuredCurve",
    "MeasuredVertebra",
    "analyse_directory",
    "analyse_reconstruction",
    "build_report",
    "imaging_report",
    "measure_curvature",
]
