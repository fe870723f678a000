"""The paper's board experiment (``controller.experiments.board``) as a worker job."""

from __future__ import annotations

from typing import Any

from controller.errors import ConfigError
from controller.worker.job import ControlJob


def make_board_job(params: dict[str, Any]) -> ControlJob:
    try:
        from controller.experiments import board
    except ImportError as e:
        raise ConfigError(f"the board job needs controller.experiments.board, which is not installed ({e})") from e
    raise ConfigError(f"board job: integration with {board.__name__} is pending")
