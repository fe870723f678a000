"""Outer loop (7): one small class per task, each returning its block of the virtual input v*."""

from controller.tasks.base import MotionTask, Task, TickContext
from controller.tasks.force import ContactForceTask
from controller.tasks.orientation import OrientationTask, rotation_error
from controller.tasks.position import PositionTask
from controller.tasks.posture import PostureTask
from controller.tasks.references import References

__all__ = [
    "ContactForceTask",
    "MotionTask",
    "OrientationTask",
    "PositionTask",
    "PostureTask",
    "References",
    "Task",
    "TickContext",
    "rotation_error",
]
