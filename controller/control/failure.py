"""What the loop does when the QP gives no command: hold, then stop. Never a silent zero torque.

Holding compensates gravity and Coriolis, brakes the joints and keeps pressing with the last commanded contact
force (so the probe neither drops onto nor jumps off the patient); after ``max_hold_ticks`` consecutive failures
the policy asks for a controlled stop, which the scan procedure turns into lift-off and retract.
"""

from __future__ import annotations

from dataclasses import dataclass

from controller.dynamics import ArmModel
from controller.errors import ConfigError, QpError
from controller.qp.contact import ContactModel
from controller.robots.base import Action
from controller.types import FloatArray


@dataclass(frozen=True)
class HoldDecision:
    action: Action
    stop: bool  # True: stop holding and start the controlled stop / retract
    consecutive_failures: int
    reason: str


class QpFailurePolicy:
    def __init__(self, max_hold_ticks: int = 20, brake_per_s: float = 10.0) -> None:
        if max_hold_ticks < 1:
            raise ConfigError(f"max_hold_ticks={max_hold_ticks} is not allowed; it must be >= 1")
        self.max_hold_ticks = max_hold_ticks
        self.brake_per_s = brake_per_s
        self.consecutive_failures = 0
        self.total_failures = 0

    def on_success(self) -> None:
        self.consecutive_failures = 0

    def on_failure(
        self,
        error: QpError,
        model: ArmModel,
        q_rad: FloatArray,
        dq_rad_s: FloatArray,
        contact: ContactModel,
        force_last: FloatArray,
    ) -> HoldDecision:
        """The hold command at (q, q̇); ``model.state`` must hold the terms at this (q, q̇)."""
        self.consecutive_failures += 1
        self.total_failures += 1
        dyn = model.state
        ddq = -self.brake_per_s * dq_rad_s
        tau = model.mass_matrix(q_rad) @ ddq + dyn.h
        if contact.n_c and force_last.shape == (contact.n_c,):
            tau -= dyn.J_local.T @ (contact.B_c @ force_last)
        stop = self.consecutive_failures >= self.max_hold_ticks
        reason = f"{error} ({self.consecutive_failures} consecutive)"
        return HoldDecision(Action(tau_nm=tau, ddq_rad_s2=ddq), stop, self.consecutive_failures, reason)
