"""Choose the robot backend from its configuration; hardware modules are imported only when asked for."""

from __future__ import annotations

from controller.errors import UnknownChoice
from controller.robots.base import Robot
from controller.robots.config import ROBOT_KINDS, RobotConfig


def make_robot(config: RobotConfig) -> Robot:
    if config.kind == "sim":
        from controller.robots.sim import SimRobot

        return SimRobot(config.sim)
    if config.kind == "xarm":
        from controller.robots.xarm import XArmRobot

        return XArmRobot(config.xarm)
    raise UnknownChoice("robot.kind", config.kind, allowed=ROBOT_KINDS)
