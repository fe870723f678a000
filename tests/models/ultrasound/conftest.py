import pytest

from models.phantom import Phantom
from models.ultrasound import UltrasoundSimulator


@pytest.fixture(scope="session")
def sim(phantom: Phantom) -> UltrasoundSimulator:
    return UltrasoundSimulator(phantom)
