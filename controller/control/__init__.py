"""The two-loop controller: outer-loop tasks (7) give v*, the inner-loop QP (13) gives u = [τ; f_c]."""

from controller.control.config import ControllerConfig
from controller.control.controller import ControlOutput, ForceMotionController
from controller.control.failure import HoldDecision, QpFailurePolicy

__all__ = ["ControlOutput", "ControllerConfig", "ForceMotionController", "HoldDecision", "QpFailurePolicy"]
