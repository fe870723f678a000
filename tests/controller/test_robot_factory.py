import pytest

from controller.errors import UnknownChoice
from controller.robots import RobotConfig, make_robot


def test_unknown_robot_kind_names_the_allowed_kinds() -> None:
    with pytest.raises(UnknownChoice, match="allowed: sim, xarm"):
        make_robot(RobotConfig(kind="ufo"))  # type: ignore[arg-type]
