import json
from pathlib import Path

import pytest
from PIL import Image

from models.curvature.imaging import ANNOTATED_PNG, CORONAL_PNG, CURVATURE_JSON, analyse_reconstruction
from models.curvature.report import REPORT_SCHEMA, build_report
from tests.models.curvature.conftest import Evaluated


def test_the_imaging_job_writes_the_image_the_measurements_and_the_report_fields(
    tmp_path: Path, evaluated: list[Evaluated]
) -> None:
    item = evaluated[4]  # the double curve
    outcome = analyse_reconstruction(item.reconstruction, tmp_path)
    assert {p.name for p in outcome.files.values()} == {CORONAL_PNG, ANNOTATED_PNG, CURVATURE_JSON}
    report = outcome.report
    assert len(report["curves"]) >= 2
    for curve in report["curves"]:
        assert set(curve) >= {"upper_mm", "lower_mm", "levels", "convex", "spa_deg", "cobb_estimate_deg"}
        assert curve["convex"] in ("left", "right") and curve["upper_mm"] > curve["lower_mm"]
        assert curve["spa_deg"] >= 0 and curve["cobb_estimate_deg"] >= 0  # magnitudes; the side is in convex
    assert report["max_cobb_estimate_deg"] == max(c["cobb_estimate_deg"] for c in report["curves"])
    spacing = report["coronal"]["pixel_spacing_mm"]
    with Image.open(tmp_path / CORONAL_PNG) as png:
        assert png.mode == "L"
        assert 25.4 / png.info["dpi"][0] == pytest.approx(spacing[0], rel=1e-3)
    document = json.loads((tmp_path / CURVATURE_JSON).read_text())
    assert document["schema"] == "sonospine.curvature/1" and len(document["spinous_tips"]) == 17
    assert report["artifacts"]["coronal_png"] == CORONAL_PNG


def test_the_report_merges_the_scan_side_and_refuses_two_owners_of_a_field(evaluated: list[Evaluated]) -> None:
    imaging = {"curves": [], "max_cobb_estimate_deg": None, "artifacts": {"coronal_png": "coronal.png"}}
    scan = {"force": {"target_n": 10.0, "rms_error_n": 0.2, "max_abs_error_n": 0.7}, "artifacts": {"frames": "frames"}}
    report = build_report(imaging, scan)
    assert report["schema"] == REPORT_SCHEMA
    assert report["artifacts"] == {"frames": "frames", "coronal_png": "coronal.png"}
    assert report["force"]["target_n"] == 10.0
    with pytest.raises(ValueError, match=r"\['curves'\].*one owner"):
        build_report(imaging, {"curves": []})


def test_the_coronal_image_names_each_level_at_its_own_vertebra_not_beside_its_tip(evaluated: list[Evaluated]) -> None:
    from models.curvature.imaging import overlay_for

    item = evaluated[0]  # right thoracic 30°: thoracic tips lie well below their own arches
    names = {lv.name: lv for lv in item.phantom.truth.levels}
    labels = {text: y for _, y, text in overlay_for(item.result).labels if text in names}
    assert len(labels) == 17
    # each name sits nearer its own vertebral body than any other level's (T1–T12 included, whose tips do not)
    centres = {name: lv.body_centre_mm[1] for name, lv in names.items()}
    for name, y in labels.items():
        assert min(centres, key=lambda other: abs(centres[other] - y)) == name, (name, y)
