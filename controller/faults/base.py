"""What every injected fault is: a name, a category, the rules allowed to stop it, and ``inject`` on a running
scan through the fault rig its parts were wrapped in (``controller.faults.rig``)."""

from __future__ import annotations

import abc
from typing import TYPE_CHECKING, ClassVar, Literal

from controller.errors import ControllerError
from controller.safety import Rule

if TYPE_CHECKING:
    from controller.faults.rig import FaultRig
    from controller.scan.job import ScanJob

FaultCategory = Literal["force", "sensor", "heartbeat", "detector", "qp"]


class FaultInjectionError(ControllerError):
    """A fault could not be injected (the job is not in a state the fault needs) or its branch failed."""


class Fault(abc.ABC):
    """One fault. ``inject`` arms it on the running job; ``onset_s`` is set by the fault, or by the runner when the
    fault's effect is first seen (see the module docstring for each kind's onset)."""

    name: str
    description: str
    category: ClassVar[FaultCategory]
    stop_rules: ClassVar[tuple[Rule, ...]]  # the rules allowed to be the reason of the stop

    def __init__(self) -> None:
        self.onset_s: float | None = None

    @abc.abstractmethod
    def inject(self, rig: FaultRig, job: ScanJob) -> None:
        """Arm the fault through the job's rig; it acts from the job's next tick on."""
