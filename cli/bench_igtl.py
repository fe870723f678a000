"""``sonospine bench igtl``: frame latency over OpenIGTLink, from the streamer's timestamp to the detector's result.

The streamer (``sonospine sim us-server``) runs in its own process; this one receives its frames through the
``igtl`` source and runs the shipped detector on each (the detection pipeline's work, inline), so the latency is
what a scan on a real scanner would see: the wire, the source, and the detector's resampling and inference.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import typer

bench = typer.Typer()
STOP_GRACE_S = 10.0  # after Ctrl-C, the streamer's time to close its sockets before it is killed


def _stop(server: subprocess.Popen[str]) -> None:
    """End the streamer as a person's Ctrl-C would; one that has not ended ``STOP_GRACE_S`` later is killed. (In
    a ``make test`` run on a loaded machine one outlived the SIGINT, and with it the bench's output pipes.)"""
    server.send_signal(signal.SIGINT)
    try:
        server.wait(timeout=STOP_GRACE_S)
    except subprocess.TimeoutExpired:
        server.kill()
        server.wait(timeout=STOP_GRACE_S)


@bench.command("igtl")
def bench_igtl(
    frames: int = typer.Option(100, min=10, help="Frames to time."),
    rate_hz: float = typer.Option(10.0, "--rate-hz", help="The streamer's frame rate."),
    phantom: Path | None = typer.Option(None, help="Phantom spec (default: the demo's)."),
    render_scale: float = typer.Option(
        1.0, "--render-scale", help="The simulated scanner's image formation scale (the scan world's probe: 0.25)."
    ),
) -> None:
    """Median and p99 (ms) of the stamp → received and stamp → detected latencies, with the frames dropped."""
    from controller.scan.detection import Detector
    from controller.sensing.calibration import ProbeCalibration
    from controller.sensing.igtl_source import IgtlSourceConfig, IgtlUltrasoundSource
    from controller.world.config import DEFAULT_PHANTOM_SPEC

    spec = phantom or DEFAULT_PHANTOM_SPEC
    command = [sys.executable, "-c", "from cli.app import main; main()", "sim", "us-server", "--phantom", str(spec)]
    command += ["--port", "0", "--rate-hz", str(rate_hz), "--pose", "sweep", "--render-scale", str(render_scale)]
    server = subprocess.Popen(command, stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout is not None
        line = server.stdout.readline()
        if not line:
            typer.echo("error: the streamer did not start", err=True)
            raise typer.Exit(2)
        port = int(json.loads(line)["listening"]["port"])
        calibration = ProbeCalibration("bench", "sim")
        detector = Detector(calibration)
        source = IgtlUltrasoundSource(IgtlSourceConfig(port=port, frame_rate_hz=rate_hz), calibration)
        source.start()
        received_ms: list[float] = []
        detected_ms: list[float] = []
        pipeline_ms: list[float] = []  # received → detected: SonoSpine's own part
        deadline = time.monotonic() + 120.0 + 5.0 * frames / rate_hz
        try:
            while len(detected_ms) < frames:
                if time.monotonic() > deadline:
                    typer.echo(f"error: {len(detected_ms)} of {frames} frames arrived; {source.last_problem}", err=True)
                    raise typer.Exit(2)
                for image in source.poll(time.time()):  # the robot clock here is the wall clock
                    received_ms.append((image.received_s - image.time_s) * 1e3)
                    detector.process(image)
                    detected_s = time.time()
                    detected_ms.append((detected_s - image.time_s) * 1e3)
                    pipeline_ms.append((detected_s - image.received_s) * 1e3)
                time.sleep(0.002)
            stats = source.stats()
        finally:
            source.close()
    finally:
        _stop(server)

    def summary(values: list[float]) -> dict[str, float]:
        return {"median": round(float(np.median(values)), 2), "p99": round(float(np.percentile(values, 99)), 2)}

    result = {
        "frames": len(detected_ms),
        "rate_hz": round(stats.rate_hz, 2),
        "dropped": stats.dropped,
        "stamp_to_received_ms": summary(received_ms),
        "stamp_to_detected_ms": summary(detected_ms),
        "received_to_detected_ms": summary(pipeline_ms),
        "render_scale": render_scale,
        "target": "stamp to detected ≤ 50 ms median at 10 frames/s",
    }
    typer.echo(json.dumps(result, indent=2))
