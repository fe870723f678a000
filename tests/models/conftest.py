"""The phantom most model tests image: a right thoracic curve of 30° (T5–T12), 20 mm of tissue, BMI 21."""

import pytest

from models.phantom import Phantom, build_phantom, parse_spec

SPEC = {
    "schema": "sonospine.phantom/1",
    "name": "right-thoracic-30",
    "levels": {"from": "T1", "to": "L5"},
    "curves": [{"upper": "T5", "lower": "T12", "cobb_deg": 30.0}],
    "tissue_depth_mm": 20.0,
    "bmi": 21.0,
    "seed": 7,
}


@pytest.fixture(scope="session")
def phantom() -> Phantom:
    return build_phantom(parse_spec(SPEC))
