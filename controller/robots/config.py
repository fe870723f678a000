"""Typed configuration of the robots; importing it needs neither PyBullet nor the xArm SDK."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

RobotKind = Literal["sim", "xarm"]
ROBOT_KINDS: tuple[str, ...] = ("sim", "xarm")


@dataclass(frozen=True)
class SimConfig:
    """The PyBullet world: arm, probe, F/T sensor and the touched body."""

    gui: bool = False
    dt_s: float = 1e-3  # control and physics period (1 kHz)
    gravity_m_s2: float = 9.81


@dataclass(frozen=True)
class XArmConfig:
    """The real UFACTORY xArm 6 over its Python SDK."""

    address: str = "192.168.1.185"
    servo_rate_hz: float = 200.0  # SDK servo streaming allows 100–250 Hz


@dataclass(frozen=True)
class RobotConfig:
    kind: RobotKind = "sim"
    sim: SimConfig = field(default_factory=SimConfig)
    xarm: XArmConfig = field(default_factory=XArmConfig)
