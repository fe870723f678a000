"""A scan with its recording: frames appended during the sweep, then the coronal image, angles and report.

``RecordedScan`` wraps ``ScanJob`` for both runners: the worker (``controller.worker.jobs``, job ``scan``) and the
command line (``controller.scan.run``). During the sweep every frame goes to ``frames/`` (``sonospine.frames/1``,
written in the background in chunks of at most one second, so a crash loses at most the last second). When the
scan has ended — the probe lifted off and the arm retracted — ``result()`` reconstructs the volume, projects the
coronal image, measures the curves and returns the whole ``sonospine.report/1``; its files (``coronal.png``,
``coronal_annotated.png``, ``curvature.json``, ``force.png``) are written beside the frames. A scan stopped after
its sweep began is measured on what it recorded, and its report's ``completeness`` says it is partial: the share
of the planned sweep and the levels it reached (``controller.scan.completeness``), or why nothing was measured.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from controller.errors import ConfigError
from controller.job import Frame, JobTick
from controller.scan.completeness import completeness
from controller.scan.detection import STORED_PIXEL_MM, STORED_SHAPE
from controller.scan.job import ScanJob
from controller.scan.parts import ScanParts
from controller.scan.plan import ScanPlan
from controller.scan.report import CompletenessRecord, ImagingSummary, ScanReport

FRAMES_DIR = "frames"
FORCE_PNG = "force.png"
MIN_FRAMES = 11  # fewer tracked frames than this make no volume worth measuring

PartsFactory = Callable[[], ScanParts]


def stored_geometry() -> Any:
    from models.ultrasound.geometry import ProbeGeometry

    return ProbeGeometry(width_px=STORED_SHAPE[1], height_px=STORED_SHAPE[0], pixel_mm=STORED_PIXEL_MM)


class RecordedScan:
    """A ``ControlJob`` (start / step / request_stop / result) that records its frames and reports its angles.

    ``make_parts`` builds the scan's parts when the scan starts (connecting a robot, starting a simulated world or
    opening sensors is set-up work, done under the worker's set-up heartbeat)."""

    records_own_frames = True  # the worker shell leaves the frames to this job (sonospine.frames/1, not its own)

    def __init__(self, plan: ScanPlan, make_parts: PartsFactory, folder: Path | None = None, analyse: bool = True):
        self.plan = plan
        self.make_parts = make_parts
        self.folder = folder
        self.analyse = analyse
        self._job: ScanJob | None = None
        self._frames: Any = None
        self._samples: list[tuple[float, float, float]] = []
        self._next_sample_s = 0.0
        self.robot_record: dict[str, Any] | None = None  # the robot it runs on, for the report

    def bind_artifacts(self, folder: Path) -> None:
        """Where the recording goes (the worker shell calls this with the scan's artifact folder)."""
        self.folder = folder

    @property
    def job(self) -> ScanJob:
        if self._job is None:
            raise ConfigError("the scan has not started: RecordedScan.start() builds its job")
        return self._job

    @property
    def dt_s(self) -> float:
        return self.job.dt_s

    # --- ControlJob ----------------------------------------------------------------------------------------

    @property
    def done(self) -> bool:
        return self._job is not None and self._job.done

    def start(self) -> None:
        from models.reconstruction import FramesWriter

        if self.folder is None:
            raise ConfigError("RecordedScan needs a folder for its frames before start() (bind_artifacts)")
        # What result() needs, imported now, in the set-up phase: importing scipy.stats, matplotlib and the imaging
        # packages holds the GIL for seconds, which after the loop has started would starve the heartbeat threads.
        import matplotlib.pyplot  # noqa: F401

        import models.curvature  # noqa: F401

        self._job = ScanJob.prepared(self.plan, self.make_parts())  # measures and plans; refuses before moving
        self.folder.mkdir(parents=True, exist_ok=True)
        self._frames = FramesWriter(
            self.folder / FRAMES_DIR, geometry=stored_geometry(), background=True, meta={"plan": plan_json(self.plan)}
        )
        try:
            self._job.start()
        except BaseException:
            self._frames.close()
            self._job.close()
            raise

    def step(self) -> JobTick:
        tick = self.job.step()
        frame = tick.frame
        if frame is not None and frame.detection and frame.detection.get("in_sweep"):
            self._frames.append(self._tracked(frame))
        if tick.time_s + 1e-9 >= self._next_sample_s or tick.done:
            self._next_sample_s = tick.time_s + 0.02
            self._samples.append((tick.time_s, tick.force_n or 0.0, tick.target_force_n or 0.0))
        if tick.done:
            self._frames.close()
        return tick

    def request_stop(self, reason: str) -> None:
        self.job.request_stop(reason)

    def set_link_alive(self, alive: bool) -> None:
        self.job.set_link_alive(alive)

    def close(self) -> None:
        if self._job is not None:
            self._job.close()
        if self._frames is not None:
            self._frames.close()

    def report(self) -> ScanReport:
        """The whole ``sonospine.report/1``: the scan's own fields, then (after a long enough sweep) the imaging's."""
        from models.curvature import analyse_directory
        from models.curvature.imaging import ImagingConfig
        from models.curvature.measure import CurvatureConfig
        from models.errors import ModelsError

        assert self.folder is not None
        self.close()
        report = self.job.report().model_copy(
            update={
                "plan": plan_json(self.plan),
                "artifacts": {"frames": FRAMES_DIR, "force_plot": FORCE_PNG, "telemetry": "telemetry.csv"},
                "robot": self.robot_record,
            }
        )
        force_plot(self._samples, self.job, self.folder / FORCE_PNG)
        no_result: str | None = None
        if not self.analyse:
            no_result = "the imaging was not asked for"
        elif report.frames < MIN_FRAMES:
            no_result = f"too few frames to reconstruct ({report.frames}; at least {MIN_FRAMES})"
        else:
            try:
                # Levels are named only from the whole region (models.curvature.levels counts every planned process);
                # a stopped sweep is measured without them and its reach is estimated from the marks instead.
                whole = report.state == "done"
                levels = (self.job.geometry.levels or None) if whole else None
                config = ImagingConfig(curvature=CurvatureConfig(levels=levels))
                outcome = analyse_directory(self.folder / FRAMES_DIR, self.folder, config)
            except ModelsError as error:
                # Too short or too poor a sweep to measure: the scan's record still stands, and says why.
                no_result = f"{type(error).__name__}: {error}"
                report = report.model_copy(update={"imaging": ImagingSummary(error=no_result)})
            else:
                imaging = outcome.report
                report = ScanReport.model_validate(
                    {**report.to_json(), **imaging, "artifacts": {**report.artifacts, **imaging.get("artifacts", {})}}
                )
        return report.model_copy(update={"completeness": self._completeness(report, no_result)})

    def _completeness(self, report: ScanReport, no_result: str | None) -> CompletenessRecord:
        job = self.job
        return completeness(
            state=report.state,
            stop_reason=report.stop_reason,
            sweep_start_y_mm=job.sweep.start_y_mm,
            sweep_end_y_mm=job.sweep.end_y_mm,
            reached_y_mm=job.record.reached_y_mm,
            levels_cranial_first=job.geometry.region.levels,
            region_length_mm=job.geometry.region.length_mm,
            no_result=no_result,
        )

    def result(self) -> dict[str, Any]:
        return self.report().to_json()

    # --- helpers ------------------------------------------------------------------------------------------

    def _tracked(self, frame: Frame) -> Any:
        """The job's frame as a ``models.reconstruction.TrackedFrame`` (scan frame S, stored pixel grid)."""
        from models.reconstruction import FrameDetection, TrackedFrame

        d = frame.detection or {}
        scale = 640 / STORED_SHAPE[1]
        detection = FrameDetection(
            present=bool(d["present"]) and d["confidence"] >= self.job.guidance.config.min_confidence,
            confidence=float(d["confidence"]),
            x_px=(float(d["x_px"]) + 0.5) / scale - 0.5,
            y_px=(float(d["y_px"]) + 0.5) / scale - 0.5,
            lateral_offset_mm=float(d["lateral_offset_mm"]),
        )
        force = float(-frame.T_world_probe[:3, 2] @ frame.wrench_world[:3])
        return TrackedFrame(
            frame.image, self.job.surface.to_patient(frame.T_world_probe), frame.time_s, force, detection
        )


def force_plot(samples: list[tuple[float, float, float]], job: ScanJob, path: Path) -> None:
    """Force against target over the whole scan, with the phase changes marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not samples:
        return
    a = np.asarray(samples)
    top = max(float(a[:, 1].max()), float(a[:, 2].max()), 1.0)
    fig, ax = plt.subplots(figsize=(10, 3.6), constrained_layout=True)
    ax.plot(a[:, 0], a[:, 2], "r--", lw=1.5, label="target")
    ax.plot(a[:, 0], a[:, 1], "b-", lw=0.9, label="measured (F/T)")
    for t in job.procedure.status.transitions:
        if t.source != t.target:
            ax.axvline(t.time_s, color="0.8", lw=0.6)
            ax.text(t.time_s, top * 1.02, t.target, fontsize=7, rotation=90, va="bottom", color="0.4")
    r = job.report().force
    rms, worst = r.rms_error_n or float("nan"), r.max_abs_error_n or float("nan")
    ax.set(
        xlabel="time [s]",
        ylabel="pressing force [N]",
        ylim=(min(0.0, float(a[:, 1].min())) - 0.2, top * 1.25),
        title=f"force during the scan — sweep RMS error {rms:.3f} N, max {worst:.3f} N",
    )
    ax.legend(loc="lower right")
    ax.grid(alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plan_json(plan: ScanPlan) -> dict[str, Any]:
    return {k: (str(v) if isinstance(v, Path) else v) for k, v in plan.__dict__.items()}


def jsonable(value: Any) -> Any:
    """JSON-ready: numpy scalars to Python, paths to strings, NaN/inf to null."""
    if isinstance(value, dict):
        return {k: jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.floating | np.integer):
        return jsonable(value.item())
    if isinstance(value, Path):
        return str(value)
    return value
