"""``sonospine sim xarm-double``: a process standing in for the xArm 6 controller box (and its FT300).

It serves the SDK's calls on a TCP port (``controller.robots.xarm.double``), moves the PyBullet arm with them in
real time, and with ``--ft-pty`` streams the FT300's frames on a pseudo-terminal. It prints one JSON line when it
listens — the address for a robot record (``double://HOST:PORT``), the FT300's port, and what a driver must be
configured with to match the simulated arm (its TCP offset and the sensor's mount) — and one with its statistics
at the end (``--duration-s`` or SIGTERM / Ctrl-C).
"""

from __future__ import annotations

import json
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np

from controller.robots.config import SimConfig
from controller.world.xarm_double.box import BoxConfig
from controller.world.xarm_double.server import DoubleConfig, DoubleStats, XArmDouble

# The simulated arm's flange (link6) to probe tip: ft_sensor 0 + probe 0.0375 + tip 0.12 m along the flange's z
# (controller/robots/assets/xarm6/xarm6_probe.urdf). A driver of this arm sets this TCP offset.
TCP_OFFSET_MM_RAD = (0.0, 0.0, 157.5, 0.0, 0.0, 0.0)


def make_double(phantom_dir: Path | None, config: DoubleConfig) -> XArmDouble:
    """The double over an empty table, or over the simulated world of ``phantom_dir`` (the arm parked above it)."""
    if phantom_dir is None:
        from controller.robots.sim import SimRobot

        return XArmDouble(SimRobot(SimConfig(dt_s=config.box.physics_dt_s)), config)
    from controller.world import WorldConfig
    from controller.world.sim_world import SimWorld

    world = SimWorld(WorldConfig.from_json(phantom_dir, {}))
    robot = world.robot
    robot.config = SimConfig(**{**asdict(robot.config), "bodies": robot.config.bodies, "dt_s": config.box.physics_dt_s})
    return XArmDouble(robot, config)


def announcement(double: XArmDouble) -> dict[str, Any]:
    mount = double.box.mount
    return {
        "listening": double.address,
        "host": double.host,
        "port": double.port,
        "ft300_port": double.ft300.port if double.ft300 is not None else None,
        "tcp_offset_mm_rad": list(TCP_OFFSET_MM_RAD),
        "tool_mount": {
            "mass_kg": round(mount.mass_kg, 6),
            "p_probe_sensor_m": np.round(mount.p_probe_sensor_m, 6).tolist(),
            "com_sensor_m": np.round(mount.com_sensor_m, 6).tolist(),
        },
        "physics_dt_s": double.config.box.physics_dt_s,
        "servo_cycle_hz": double.config.box.servo_cycle_hz,
        "report_hz": double.config.report_hz,
    }


def run(
    phantom_dir: Path | None,
    config: DoubleConfig,
    announce: Callable[[dict[str, Any]], None],
    duration_s: float | None = None,
) -> DoubleStats:
    double = make_double(phantom_dir, config)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        stop.set()

    previous = signal.signal(signal.SIGTERM, on_signal)
    double.start()
    try:
        announce(announcement(double))
        deadline = None if duration_s is None else time.monotonic() + duration_s
        while not stop.is_set() and (deadline is None or time.monotonic() < deadline):
            stop.wait(0.1)
    except KeyboardInterrupt:
        pass
    finally:
        stats = double.stats()
        double.stop()
        signal.signal(signal.SIGTERM, previous)
    return stats


def announce_json(document: dict[str, Any]) -> None:
    print(json.dumps(document), flush=True)


def config_from_options(
    host: str, port: int, ft_pty: bool, report_hz: float, physics_dt_s: float, feedback_latency_s: float
) -> DoubleConfig:
    box = BoxConfig(physics_dt_s=physics_dt_s, feedback_latency_s=feedback_latency_s)
    return DoubleConfig(host=host, port=port, report_hz=report_hz, ft_pty=ft_pty, box=box)
