from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from models.errors import SpecError
from models.phantom import load_spec, parse_spec


def test_example_spec_is_valid_and_defaults_are_documented(spec_dict: dict[str, Any]) -> None:
    spec = parse_spec(spec_dict)
    assert spec.levels.names[0] == "T1" and spec.levels.names[-1] == "L5" and len(spec.levels.names) == 17
    assert (spec.kyphosis_deg, spec.lordosis_deg, spec.vertebra_scale) == (30.0, 35.0, 1.0)
    assert spec.curves[0].rotation_deg == pytest.approx(6.0)
    assert parse_spec(spec.to_json_dict()) == spec


@pytest.mark.parametrize(
    ("mutate", "field", "detail"),
    [
        (lambda d: d["curves"][0].update(upper="T13"), "curves[0].upper", "unknown level 'T13'; allowed: T1..T12"),
        (lambda d: d["levels"].update({"from": "C7"}), "levels.from", "unknown level 'C7'"),
        (lambda d: d["curves"][0].update(upper="L1"), "curves[0]", "'upper' (L1) must be cranial to 'lower' (T12)"),
        (lambda d: d["levels"].update(to="T1"), "levels", "'from' (T1) must be cranial to 'to' (T1)"),
        (
            lambda d: d["curves"].append({"upper": "T10", "lower": "L3", "cobb_deg": -20.0}),
            "curves",
            "overlap; curves may share at most one end vertebra",
        ),
        (lambda d: d["curves"][0].update(cobb_deg=95.0), "curves[0].cobb_deg", "less than or equal to 90"),
        (lambda d: d["curves"][0].update(cobb_deg=-91.0), "curves[0].cobb_deg", "greater than or equal to -90"),
        (lambda d: d.pop("bmi"), "bmi", "required field is missing"),
        (lambda d: d["curves"][0].pop("cobb_deg"), "curves[0].cobb_deg", "required field is missing"),
        (lambda d: d.update(schema="sonospine.phantom/2"), "schema", "allowed: 'sonospine.phantom/1'"),
        (lambda d: d.update(tissue_depth_mm=2.0), "tissue_depth_mm", "greater than or equal to 5"),
        (lambda d: d.update(colour="red"), "colour", "Extra inputs are not permitted"),
        (lambda d: d["levels"].update(to="L1"), "curves", "outside levels T1–L1"),
    ],
)
def test_bad_spec_names_the_field(
    spec_dict: dict[str, Any], mutate: Callable[[dict[str, Any]], None], field: str, detail: str
) -> None:
    mutate(spec_dict)
    if field == "curves" and "outside" in detail:
        spec_dict["curves"][0].update(upper="T5", lower="L3")
    with pytest.raises(SpecError) as err:
        parse_spec(spec_dict)
    assert f"'{field}'" in str(err.value)
    assert detail in str(err.value)


def test_double_curve_sharing_an_end_vertebra_is_allowed(spec_dict: dict[str, Any]) -> None:
    spec_dict["curves"] = [
        {"upper": "T5", "lower": "T11", "cobb_deg": 35.0},
        {"upper": "T11", "lower": "L4", "cobb_deg": -25.0},
    ]
    assert len(parse_spec(spec_dict).curves) == 2


def test_spec_file_that_is_not_json_is_a_spec_error(tmp_path: Path) -> None:
    path = tmp_path / "spec.json"
    path.write_text("{not json")
    with pytest.raises(SpecError, match="not valid JSON"):
        load_spec(path)
