"""The UFACTORY xArm 6 over ``xarm-python-sdk`` (optional extra ``.[xarm]``; imported only at connect)."""

from controller.robots.xarm.codes import XArmState
from controller.robots.xarm.robot import XArmRobot, pose_to_matrix
from controller.robots.xarm.sdk import XArmSdk, load_sdk
from controller.robots.xarm.servo import ServoIntegrator, ServoStep
from controller.robots.xarm.wrench_source import (
    FT300WrenchSource,
    ToolMount,
    WrenchReading,
    WrenchSource,
    XArmFtWrenchSource,
)

__all__ = [
    "FT300WrenchSource",
    "ServoIntegrator",
    "ServoStep",
    "ToolMount",
    "WrenchReading",
    "WrenchSource",
    "XArmFtWrenchSource",
    "XArmRobot",
    "XArmSdk",
    "XArmState",
    "load_sdk",
    "pose_to_matrix",
]
