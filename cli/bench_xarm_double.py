"""``sonospine bench xarm-double``: the servo loop's timing through the hardware double, as a scan would see it.

The double (``sonospine sim xarm-double``) runs in its own process; this one connects ``XArmRobot`` through
``DoubleSdk`` (and the FT300 driver on the double's pty) and streams holding targets at the robot's control period
in real time, timing each tick's read (joints, pose, F/T) and send. A scan through the double needs the tick well
inside the period (5 ms at 200 Hz); the double's own physics lag is reported beside it.
"""

from __future__ import annotations

import json
import selectors
import signal
import subprocess
import sys
import time
from typing import Any

import numpy as np
import typer

bench = typer.Typer()


def _spawn(timeout_s: float = 90.0) -> tuple[subprocess.Popen[str], dict[str, Any]]:
    command = [
        sys.executable,
        "-c",
        "from cli.app import main; main()",
        "sim",
        "xarm-double",
        "--port",
        "0",
        "--ft-pty",
    ]
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    assert process.stdout is not None
    selector = selectors.DefaultSelector()
    selector.register(process.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and process.poll() is None:
        if selector.select(timeout=0.5):
            line = process.stdout.readline()
            if line.startswith('{"listening"'):
                return process, json.loads(line)
    process.kill()
    raise RuntimeError(f"the double did not start within {timeout_s} s")


def _ms(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples) * 1e3
    return {"median_ms": round(float(np.median(a)), 3), "p99_ms": round(float(np.percentile(a, 99)), 3)}


@bench.command("xarm-double")
def bench_xarm_double(
    ticks: int = typer.Option(1000, min=50, help="Servo ticks to time."),
    servo_rate_hz: float = typer.Option(200.0, "--servo-rate-hz", help="The driver's servo rate (100–250 Hz)."),
) -> None:
    """Median and p99 (ms) of a tick's read and send through the double, late ticks, and the double's lag."""
    from controller.robots import Action, XArmConfig
    from controller.robots.xarm import ToolMount, XArmRobot

    process, announced = _spawn()
    try:
        mount = announced["tool_mount"]
        robot = XArmRobot(
            XArmConfig(
                address=announced["listening"],
                ft300_port=announced["ft300_port"],
                tcp_offset_mm_rad=tuple(announced["tcp_offset_mm_rad"]),
                reduced_tcp_boundary_mm=(700, 100, 400, -400, 900, 100),
                servo_rate_hz=servo_rate_hz,
            ),
            mount=ToolMount(
                p_probe_sensor_m=np.asarray(mount["p_probe_sensor_m"]),
                mass_kg=float(mount["mass_kg"]),
                com_sensor_m=np.asarray(mount["com_sensor_m"]),
            ),
        )
        robot.connect()
        reads, sends, late = [], [], 0
        period = robot.control_period_s
        hold = Action(tau_nm=np.zeros(6), ddq_rad_s2=np.zeros(6))
        next_tick = time.monotonic()
        for _ in range(ticks):
            t0 = time.perf_counter()
            robot.get_observation()
            t1 = time.perf_counter()
            robot.send_action(hold)
            t2 = time.perf_counter()
            reads.append(t1 - t0)
            sends.append(t2 - t1)
            next_tick += period
            delay = next_tick - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                late += 1
                next_tick = time.monotonic()
        robot.disconnect()
    finally:
        process.send_signal(signal.SIGTERM)
        out, _ = process.communicate(timeout=30)
    stats = [json.loads(line)["stats"] for line in out.splitlines() if line.startswith('{"stats"')]
    ticks_late = {"late_ticks": late, "ticks": ticks, "period_ms": round(period * 1e3, 3)}
    result = {"read": _ms(reads), "send": _ms(sends), **ticks_late, "double": stats[-1] if stats else None}
    typer.echo(json.dumps(result, indent=2))
