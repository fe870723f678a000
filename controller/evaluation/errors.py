"""Errors of the evaluation package; each names the field, the value and what is allowed."""

from __future__ import annotations

from controller.errors import ConfigError, ControllerError


class EvaluationError(ControllerError):
    """An evaluation could not be carried out on the data it was given."""


class PopulationRequestError(EvaluationError, ConfigError):
    """A population run was asked for with a value outside what is allowed; nothing has started."""


class ClusterUnreachable(EvaluationError):
    """The Ray cluster named by ``--address`` does not answer."""
