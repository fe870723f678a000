"""``sonospine calibrate probe|camera`` (the procedures, here in the simulated world) and ``sonospine eval
calibration`` (scans with the recovered and the true probe calibration compared)."""

from __future__ import annotations

import contextlib
import functools
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

from controller.errors import ControllerError
from controller.world.config import DEFAULT_PHANTOM_SPEC

if TYPE_CHECKING:
    from controller.calibration.simulated import SimulatedProbeCalibration
    from controller.sensing.calibration import CameraCalibration, ProbeCalibration

app = typer.Typer(help="Calibrate the set-up's sensors (the simulated set-up; the real procedures are documented).")
evaluate = typer.Typer()


def _start_record(path: Path | None, robot: str, kind: str, default: Any) -> Any:
    """The record to improve: ``path`` if given (refused if it is another robot's or of another kind)."""
    from controller.errors import CalibrationError
    from controller.sensing.calibration import load_calibration

    if path is None:
        return default
    record = load_calibration(path, robot=robot)
    if record.to_json()["kind"] != kind:
        raise CalibrationError(f"{path} is a {record.to_json()['kind']} calibration; this procedure needs a {kind} one")
    return record


def _world(phantom: Path, out: Path, **config: Any) -> Any:
    from cli.scan import prepare_phantom
    from controller.world.config import WorldConfig
    from controller.world.sim_world import SimWorld

    return SimWorld(WorldConfig(phantom_dir=prepare_phantom(phantom, out), **config))


ROBOT_HELP = "The robot's name in the console: the record names its arm, and another robot refuses it."


@contextlib.contextmanager
def _refused() -> Iterator[None]:
    """What the set-up or the procedure refuses: one line on stderr and exit code 2, no traceback."""
    from models.errors import ModelsError

    try:
        yield
    except (ControllerError, ModelsError) as error:
        typer.echo(f"error: {error}", err=True)
        raise typer.Exit(2) from error


def _publish(record: ProbeCalibration | CameraCalibration, path: Path, summary: dict[str, Any]) -> None:
    """Write the new record and print what the procedure measured."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record.to_json(), indent=2) + "\n")
    typer.echo(json.dumps(summary, indent=2))
    typer.echo(f"calibration: {path}")


def probe_calibration_in_sim(
    phantom: Path,
    out: Path,
    lag_ms: float,
    spacing_error_percent: float,
    duration_s: float,
    start: Path | None,
    robot: str | None = None,
) -> SimulatedProbeCalibration:
    from controller.calibration.simulated import calibrate_probe_in_sim
    from controller.calibration.wiggle import WiggleConfig
    from controller.world.parts import SIM_ROBOT, nominal_probe_calibration

    robot = robot or SIM_ROBOT
    nominal = nominal_probe_calibration(robot)
    wrong = nominal.with_values(
        spacing_lateral_mm=nominal.spacing_lateral_mm * (1 + spacing_error_percent / 100),
        method=f"simulated: data sheet with a {spacing_error_percent:g} % spacing error",
    )
    initial = _start_record(start, robot, "probe", wrong)
    wiggle = WiggleConfig(duration_s=duration_s)  # refused here, before the world is built, when out of range
    world = _world(
        phantom, out, rendering="inline", image_lag_s=lag_ms / 1e3, scanner_latency_s=max(0.08, lag_ms / 1e3)
    )
    return calibrate_probe_in_sim(world, initial, robot=robot, wiggle=wiggle)


def _probe_summary(run: SimulatedProbeCalibration) -> dict[str, Any]:
    r = run.result
    return {
        "lag_ms": round(1e3 * r.calibration.lag_s, 2),
        "lag_true_ms": round(1e3 * run.true_lag_s, 2),
        "lag_error_ms": round(run.lag_error_ms, 2),
        "lag_coarse_plus_ms": round(1e3 * r.coarse_lag.lag_s, 2),
        "correlation": round(r.coarse_lag.correlation, 4),
        "spacing_lateral_mm": round(r.calibration.spacing_lateral_mm, 5),
        "spacing_before_mm": round(r.previous.spacing_lateral_mm, 5),
        "spacing_error_percent": round(run.spacing_error_percent, 3),
        "fit_residual_mm": round(r.spacing.residual_lateral_mm, 3),
        "images": r.spacing.frames,
        "detection_rounds": r.rounds,
        "probe_motion_mm": round(r.probe_motion_mm, 2),
        "version": r.calibration.version,
    }


@app.command("probe")
def calibrate_probe(
    phantom: Path = typer.Option(DEFAULT_PHANTOM_SPEC, help="Phantom spec of the simulated patient."),
    lag_ms: float = typer.Option(80.0, help="Image lag the simulated scanner injects [ms] (0–500)."),
    spacing_error: float = typer.Option(2.0, help="Error of the starting record's lateral spacing [%]."),
    duration: float = typer.Option(10.0, help="Wiggle duration [s] (4–60)."),
    calibration: Path | None = typer.Option(None, help="Start from this probe calibration record (JSON)."),
    robot: str = typer.Option("sim", help=ROBOT_HELP),
    out: Path = typer.Option(Path("out/calibration"), help="Folder for probe_calibration.json."),
) -> None:
    """Temporal and lateral spatial calibration of the probe from a wiggle over L4 (simulated)."""
    with _refused():
        run = probe_calibration_in_sim(phantom, out, lag_ms, spacing_error, duration, calibration, robot)
    _publish(run.result.calibration, out / "probe_calibration.json", _probe_summary(run))


@app.command("camera")
def calibrate_camera(
    phantom: Path = typer.Option(DEFAULT_PHANTOM_SPEC, help="Phantom spec of the simulated patient."),
    offset_mm: float = typer.Option(10.0, help="Translation error injected into the starting record [mm]."),
    angle_deg: float = typer.Option(2.0, help="Rotation error injected into the starting record [°]."),
    touch_error_mm: float = typer.Option(0.3, help="The technician's touch error per axis [mm]."),
    seed: int = typer.Option(0, help="Seed of the injected error and of the touches."),
    calibration: Path | None = typer.Option(None, help="Start from this camera calibration record (JSON)."),
    robot: str = typer.Option("sim", help=ROBOT_HELP),
    out: Path = typer.Option(Path("out/calibration"), help="Folder for camera_calibration.json."),
) -> None:
    """Depth camera to robot extrinsic calibration from six touched fiducial spheres (simulated)."""
    from controller.calibration.simulated import calibrate_camera_in_sim, perturbed
    from controller.world.depth_camera import SimDepthCamera

    with _refused():
        world = _world(phantom, out, rendering="inline")
        world.robot.connect()
        injected = perturbed(SimDepthCamera(world).nominal_calibration(robot), offset_mm, angle_deg, seed)
        initial = _start_record(calibration, robot, "camera", injected)
        run = calibrate_camera_in_sim(world, initial, robot=robot, touch_error_mm=touch_error_mm, seed=seed)
    r = run.result
    summary = {
        "translation_error_mm": round(run.translation_error_mm, 3),
        "rotation_error_deg": round(run.rotation_error_deg, 4),
        "correction_mm": round(r.change_mm, 2),
        "correction_deg": round(r.change_deg, 3),
        "fit_rms_mm": round(r.fit.residual_mm, 3),
        "fit_max_mm": round(r.fit.max_residual_mm, 3),
        "fiducials": r.fit.pairs,
        "version": r.calibration.version,
    }
    _publish(r.calibration, out / "camera_calibration.json", summary)


@evaluate.command("calibration")
def eval_calibration(
    phantom: Path = typer.Option(DEFAULT_PHANTOM_SPEC, help="Phantom spec of the simulated patient."),
    lag_ms: float = typer.Option(80.0, help="Image lag the simulated scanner injects [ms]."),
    spacing_error: float = typer.Option(2.0, help="Error of the starting record's lateral spacing [%]."),
    imaging: str = typer.Option("process", help="process or inline (rendering and detection of the scans)."),
    out: Path = typer.Option(Path("out/eval-calibration"), help="Folder for the calibration and both scans."),
) -> None:
    """Calibrate the probe from a wiggle, then scan with the recovered and with the true calibration (the
    simulated scanner's own geometry and lag) and compare the curves' SPA."""
    from cli.scan import scan_plan
    from controller.scan.run import run_scan
    from controller.world.config import WorldConfig
    from controller.world.parts import nominal_probe_calibration, sim_scan_parts
    from controller.world.sim_world import SimWorld

    with _refused():
        run = probe_calibration_in_sim(phantom, out / "wiggle", lag_ms, spacing_error, 10.0, None)
        recovered = run.result.calibration
        truth = nominal_probe_calibration().with_values(lag_s=lag_ms / 1e3, method="simulated: the scanner's truth")
        reports = {}
        for name, probe in (("true", truth), ("recovered", recovered), ("uncalibrated", run.result.previous)):
            phantom_dir = out / "wiggle" / "phantom"
            config = WorldConfig(phantom_dir=phantom_dir, rendering=imaging, image_lag_s=lag_ms / 1e3)  # type: ignore[arg-type]
            world = SimWorld(config)
            plan = scan_plan(phantom_dir, None, None, None, 3.0, imaging)
            folder = out / name
            folder.mkdir(parents=True, exist_ok=True)
            outcome = run_scan(plan, functools.partial(sim_scan_parts, world, probe_calibration=probe), folder)
            reports[name] = outcome.report.to_json()
            typer.echo(f"{name}: {reports[name]['state']}, {outcome.wall_s:.0f} s", err=True)

    def spa(report: dict[str, Any]) -> list[float]:
        return [float(c["spa_deg"]) if c.get("spa_deg") is not None else math.nan for c in report.get("curves", [])]

    true_spa = spa(reports["true"])

    def shown(values: list[float]) -> list[float | None]:
        return [round(v, 3) if math.isfinite(v) else None for v in values]

    summary: dict[str, Any] = {"calibration": _probe_summary(run), "spa_true_deg": shown(true_spa)}
    for name in ("recovered", "uncalibrated"):
        other = spa(reports[name])
        summary[f"spa_{name}_deg"] = shown(other)
        if len(other) == len(true_spa) and other and all(math.isfinite(v) for v in other + true_spa):
            difference = max(abs(a - b) for a, b in zip(other, true_spa, strict=True))
            summary[f"spa_{name}_minus_true_max_deg"] = round(difference, 3)
        else:
            summary[f"spa_{name}_minus_true_max_deg"] = None  # the curves differ in number: compare by hand
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    typer.echo(json.dumps(summary, indent=2))
