import copy
from typing import Any

import pytest

BASE_SPEC: dict[str, Any] = {
    "schema": "sonospine.phantom/1",
    "name": "right-thoracic-30",
    "levels": {"from": "T1", "to": "L5"},
    "curves": [{"upper": "T5", "lower": "T12", "cobb_deg": 30.0}],
    "tissue_depth_mm": 20.0,
    "bmi": 21.0,
    "seed": 7,
}


@pytest.fixture
def spec_dict() -> dict[str, Any]:
    return copy.deepcopy(BASE_SPEC)
