"""Not a test: a headless scan through the xArm double with a per-tick trace, the diagnosis behind docs/xarm.md
("A scan through the double"). Per tick: the probe speed as the safety monitor measures it (20 ms window of the
reported TCP), the double's true tip speed (``DoubleControl.status`` every EVERY ticks), q, the measured and the
commanded joint velocities, the F/T force, and the monitor's near-patient inputs.

    PYTHONPATH=. RT=10 RATE=100 python tests/controller/robots/xarm/trace_scan_through_double.py L4 L1 TAG 150

RT > 0 puts the double's threads and the scan's in SCHED_FIFO (as a hardware robot's worker runs). Writes
/tmp/dbl/run/scanTAG/report.json and /tmp/dbl/trace_TAG.json.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from double_process import start_double

from cli.scan import prepare_phantom
from controller.robots.config import XArmConfig
from controller.robots.xarm.double.client import DoubleControl
from controller.robots.xarm.robot import XArmRobot
from controller.safety import monitor as safety_monitor
from controller.safety.window import WindowedDisplacement
from controller.scan.plan import ScanPlan
from controller.worker.scheduling import enter_realtime
from controller.world.config import DEFAULT_PHANTOM_SPEC, TechnicianConfig, WorldConfig
from controller.world.sim_world import SimWorld
from controller.world.xarm_double.scan_parts import double_scan_parts
from controller.world.xarm_double.scan_run import run_paced_scan

EVERY = int(os.environ.get("EVERY", "8"))
TRACE: list[dict[str, Any]] = []
NEAR: list[tuple[float, str, float, bool]] = []
control: DoubleControl | None = None
window = WindowedDisplacement(0.02)
_get_observation, _send_action, _check_motion = (
    XArmRobot.get_observation, XArmRobot.send_action, safety_monitor.SafetyMonitor._check_motion,
)  # fmt: skip


def get_observation(self: XArmRobot) -> Any:
    o = _get_observation(self)
    status = control.status() if control is not None and len(TRACE) % EVERY == 0 else None
    p = o.T_world_probe[:3, 3].tolist()
    TRACE.append({
        "t": o.time_s, "p": p, "q": o.q_rad.tolist(), "dq_measured": self.measured_dq_rad_s.tolist(),
        "dq_reported": o.dq_rad_s.tolist(), "f_n": float(np.linalg.norm(o.wrench_world[:3])),
        "monitor_speed": window.push(o.time_s, *p),
        "true_t": status["time_s"] if status else None,
        "true_p": np.asarray(status["T_world_tip"])[:3, 3].tolist() if status else None,
    })  # fmt: skip
    return o


def send_action(self: XArmRobot, action: Any) -> Any:
    applied = _send_action(self, action)
    TRACE[-1]["ddq_applied"] = applied.ddq_rad_s2.tolist()
    TRACE[-1]["dq_commanded"] = self._servo.dq_target_rad_s.tolist()
    return applied


def check_motion(self: Any, events: Any, t: float, tick: int, x: float, y: float, z: float, q: Any, f: float) -> None:
    NEAR.append((t, self._phase.value, f, bool(self.config.motion.near_patient.contains((x, y, z)))))
    _check_motion(self, events, t, tick, x, y, z, q, f)


XArmRobot.get_observation, XArmRobot.send_action = get_observation, send_action  # type: ignore[method-assign]
safety_monitor.SafetyMonitor._check_motion = check_motion  # type: ignore[method-assign]

if __name__ == "__main__":
    out = Path("/tmp/dbl/run")
    out.mkdir(parents=True, exist_ok=True)
    phantom = out / "phantom" if (out / "phantom").exists() else prepare_phantom(DEFAULT_PHANTOM_SPEC, out)
    start, end, tag = sys.argv[1], sys.argv[2], sys.argv[3]
    rt = int(os.environ.get("RT", "0"))
    double = start_double("--ft-pty", "--phantom-dir", str(phantom))
    try:
        if rt:
            for tid in os.listdir(f"/proc/{double.process.pid}/task"):
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(rt + 1))
        technician = TechnicianConfig(start_level=start, end_level=end)
        world = SimWorld(WorldConfig(phantom_dir=phantom, technician=technician))
        config = XArmConfig(
            address=double.address, ft300_port=double.ft300_port, tcp_offset_mm_rad=double.tcp_offset_mm_rad,
            reduced_tcp_boundary_mm=(900, 0, 600, -600, 900, -100),
            servo_rate_hz=float(os.environ.get("RATE", "100")),
            stream_rate_hz=float(os.environ.get("SRATE", "250")),
        )  # fmt: skip
        control = DoubleControl(double.address)
        parts = double_scan_parts(world, config, double.tool_mount())
        if rt:
            print(enter_realtime(rt), flush=True)
        outcome = run_paced_scan(
            ScanPlan(target_force_n=8.0, speed_mm_s=3.0), parts, out / f"scan{tag}",
            max_wall_s=float(sys.argv[4]) if len(sys.argv) > 4 else 150.0, analyse=False,
        )  # fmt: skip
        report = outcome.report.to_json()
        print(json.dumps({"state": report.get("state"), "stop_reason": report.get("stop_reason"),
                          "ticks": outcome.ticks, "late": outcome.late_ticks}), flush=True)  # fmt: skip
    finally:
        Path(f"/tmp/dbl/trace_{tag}.json").write_text(json.dumps({"ticks": TRACE, "monitor": NEAR}))
        print(double.stop(), flush=True)
