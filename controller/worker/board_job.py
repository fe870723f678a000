"""The paper's board experiment (``controller.experiments.board``) as a worker job.

Parameters (from the scan plan and the backend's ``job_params``): ``target_force_n`` (the scan's force: a step
reference at that level unless ``reference`` says otherwise), ``reference`` ("step" | "sine"), ``friction_mu``,
``duration_s``, ``speed_m_s``. The board run has no retract phase: a stop request ends the slide at the next
tick and the arm is held, which is what ``BoardExperiment.request_stop`` does. Its result (the flat metrics of
``sonospine sim board``) is the job's report.
"""

from __future__ import annotations

from typing import Any

from controller.errors import ConfigError
from controller.job import JobTick

_TUNABLE = ("reference", "friction_mu", "duration_s", "speed_m_s")
# The board has no back: its region and the table's patient (for the console's depth image) are not used.
_IGNORED = ("scan_id", "robot", "gains_file", "target_force_n", "region", "phantom_dir")


class BoardJob:
    """Adapts ``BoardExperiment`` (start/step/request_stop/result) to the worker's ``ControlJob``."""

    def __init__(self, params: dict[str, Any]) -> None:
        from controller.experiments.board import BoardConfig, BoardExperiment

        unknown = set(params) - set(_TUNABLE) - set(_IGNORED)
        if unknown:
            raise ConfigError(f"board job: unknown parameter(s) {sorted(unknown)}; allowed: {sorted(_TUNABLE)}")
        settings = {k: params[k] for k in _TUNABLE if k in params}
        reference = settings.pop("reference", "step")
        force_n = params.get("target_force_n")
        self._experiment = BoardExperiment(BoardConfig(reference=reference, force_n=force_n, **settings))
        self.dt_s = self._experiment.dt_s
        self._closed = False

    def start(self) -> None:
        self._experiment.start()

    def step(self) -> JobTick:
        tick = self._experiment.step()
        if tick.done and not self._closed:
            self._experiment.close()
            self._closed = True
        return JobTick(
            time_s=tick.time_s,
            state=tick.phase,
            done=tick.done,
            force_n=tick.force_ft_n,
            target_force_n=tick.force_ref_n,
            p_world_probe_m=tick.p_world_m,
            values={
                "force_contact_n": tick.force_contact_n,
                "force_command_n": tick.force_command_n,
                "orientation_error_deg": tick.orientation_error_deg,
                "solve_time_us": tick.solve_time_us,
                "qp_ok": 1.0 if tick.qp_ok else 0.0,
                "p_ref_z_m": float(tick.p_ref_m[2]),
            },
        )

    def request_stop(self, reason: str) -> None:
        self._experiment.request_stop(reason)

    def result(self) -> dict[str, Any]:
        return dict(self._experiment.result())


def make_board_job(params: dict[str, Any]) -> BoardJob:
    return BoardJob(params)
