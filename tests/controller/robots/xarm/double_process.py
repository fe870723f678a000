"""Run ``sonospine sim xarm-double`` as its own process for a test, and read the JSON line it announces."""

from __future__ import annotations

import json
import os
import selectors
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from controller.robots.xarm import ToolMount

REPO = Path(__file__).resolve().parents[4]


@dataclass
class DoubleProcess:
    process: subprocess.Popen[str]
    announced: dict[str, Any]

    @property
    def address(self) -> str:
        return str(self.announced["listening"])

    @property
    def ft300_port(self) -> str:
        return str(self.announced["ft300_port"])

    @property
    def tcp_offset_mm_rad(self) -> tuple[float, float, float, float, float, float]:
        x, y, z, roll, pitch, yaw = (float(v) for v in self.announced["tcp_offset_mm_rad"])
        return (x, y, z, roll, pitch, yaw)

    def tool_mount(self) -> ToolMount:
        m = self.announced["tool_mount"]
        return ToolMount(
            R_probe_sensor=np.eye(3),
            p_probe_sensor_m=np.asarray(m["p_probe_sensor_m"], dtype=float),
            mass_kg=float(m["mass_kg"]),
            com_sensor_m=np.asarray(m["com_sensor_m"], dtype=float),
        )

    def stop(self) -> dict[str, Any]:
        """SIGTERM, then the statistics line it prints on the way out."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        out, _ = self.process.communicate(timeout=20)
        lines = [line for line in out.splitlines() if line.startswith('{"stats"')]
        return dict(json.loads(lines[-1])["stats"]) if lines else {}


def start_double(*args: str, timeout_s: float = 90.0) -> DoubleProcess:
    command = [sys.executable, "-c", "from cli.app import main; main()", "sim", "xarm-double", "--port", "0", *args]
    process = subprocess.Popen(
        command, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )  # fmt: skip
    assert process.stdout is not None
    selector = selectors.DefaultSelector()
    selector.register(process.stdout, selectors.EVENT_READ)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if not selector.select(timeout=0.5):
            if process.poll() is not None:
                break
            continue
        line = process.stdout.readline()
        if not line:
            break
        if line.startswith('{"listening"'):
            return DoubleProcess(process, json.loads(line))
    process.kill()
    raise RuntimeError(f"the double did not announce itself within {timeout_s} s (exit {process.poll()})")
