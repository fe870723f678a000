import copy
from typing import Any

import pytest

from models.phantom.spec import EXAMPLE_SPEC

BASE_SPEC: dict[str, Any] = EXAMPLE_SPEC  # read-only here: the fixture below hands each test its own copy


@pytest.fixture
def spec_dict() -> dict[str, Any]:
    return copy.deepcopy(BASE_SPEC)
