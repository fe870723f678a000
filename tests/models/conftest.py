"""The phantom most model tests image: the spec's example, a right thoracic curve of 30° (T5–T12), 20 mm of
tissue, BMI 21."""

import pytest

from models.phantom import Phantom, build_phantom, parse_spec
from models.phantom.spec import EXAMPLE_SPEC

SPEC = EXAMPLE_SPEC


@pytest.fixture(scope="session")
def phantom() -> Phantom:
    return build_phantom(parse_spec(SPEC))
