import pytest

from models.phantom import Phantom, build_phantom, parse_spec
from models.ultrasound import UltrasoundSimulator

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


@pytest.fixture(scope="session")
def sim(phantom: Phantom) -> UltrasoundSimulator:
    return UltrasoundSimulator(phantom)
