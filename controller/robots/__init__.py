"""Robots behind one interface (``Robot``), chosen by ``make_robot``; hardware imports happen only when asked for."""

from controller.robots.base import Action, Observation, Robot
from controller.robots.config import RobotConfig, SimConfig, XArmConfig
from controller.robots.factory import make_robot

__all__ = ["Action", "Observation", "Robot", "RobotConfig", "SimConfig", "XArmConfig", "make_robot"]
