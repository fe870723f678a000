"""Which control jobs a worker can run, by name; each is imported only when asked for."""

from __future__ import annotations

from typing import Any

from controller.errors import UnknownChoice
from controller.job import ControlJob

JOB_NAMES: tuple[str, ...] = ("board", "scan", "hold")


def make_job(name: str, params: dict[str, Any]) -> ControlJob:
    if name == "hold":  # test job: holds still; used by the backend's tests of supervision
        from controller.worker.testing import HoldJob

        return HoldJob.from_params(params)
    if name == "scan":  # the full scan of a simulated patient, recorded and measured (controller.scan.recording)
        from controller.worker.rig import scan_job

        return scan_job(params)
    if name == "board":
        from controller.worker.board_job import make_board_job

        return make_board_job(params)
    raise UnknownChoice("job", name, allowed=JOB_NAMES)
