"""``DemoRecorder``: turn the observations of a robot in teach mode into a 20 Hz ``Demonstration``.

It is fed every observation the caller gets (any rate at or above the sample rate) and keeps one per sample
period, on the first observation at or past each sample instant k / rate. The probe's twist comes from the
arm model, (v; ω) = J_world(q) q̇, when one is given (exact at the sampled instant); otherwise from the
difference to the previous observation fed in (1 ms earlier in simulation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from controller.impedance.demonstration import DEMO_SAMPLE_RATE_HZ, Demonstration, FrameNames, Provenance
from controller.impedance.errors import DemonstrationError
from controller.impedance.so3 import log_map
from controller.robots.base import Observation

FloatArray = npt.NDArray[np.float64]


class TipJacobian(Protocol):
    def tip_jacobian(self, q_rad: FloatArray, *, world: bool = True) -> FloatArray: ...


@dataclass
class DemoRecorder:
    sample_rate_hz: float = DEMO_SAMPLE_RATE_HZ
    model: TipJacobian | None = None
    _start_s: float | None = field(default=None, init=False)
    _next_k: int = field(default=0, init=False)
    _previous: Observation | None = field(default=None, init=False)
    _rows: list[tuple[float, FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]] = field(
        default_factory=list, init=False
    )

    @property
    def n_samples(self) -> int:
        return len(self._rows)

    def _twist(self, obs: Observation) -> tuple[FloatArray, FloatArray]:
        if self.model is not None:
            twist = self.model.tip_jacobian(obs.q_rad, world=True) @ obs.dq_rad_s
            return twist[:3].copy(), twist[3:].copy()
        prev = self._previous
        if prev is None or obs.time_s <= prev.time_s:
            return np.zeros(3), np.zeros(3)
        dt = obs.time_s - prev.time_s
        v = (obs.p_world_probe_m - prev.p_world_probe_m) / dt
        w = log_map(obs.R_world_probe @ prev.R_world_probe.T) / dt
        return v, w

    def observe(self, obs: Observation) -> bool:
        """Offer one observation; returns True when it became a sample."""
        if self._start_s is None:
            self._start_s = obs.time_s
        t = obs.time_s - self._start_s
        period = 1.0 / self.sample_rate_hz
        taken = False
        # Half a physics tick of slack so a 1 kHz clock summed in floating point still lands on k / 20 Hz.
        if t >= self._next_k * period - 1e-6:
            v, w = self._twist(obs)
            self._rows.append(
                (
                    t,
                    obs.p_world_probe_m.copy(),
                    obs.R_world_probe.copy(),
                    v,
                    w,
                    obs.wrench_world.copy(),
                )
            )
            self._next_k += 1
            taken = True
        self._previous = obs
        return taken

    def finish(self, demo_id: str, provenance: Provenance, frames: FrameNames | None = None) -> Demonstration:
        """The samples so far as a validated ``Demonstration`` (times from the first observation)."""
        if len(self._rows) < 2:
            raise DemonstrationError(f"recording {demo_id!r} has {len(self._rows)} samples; at least 2 are needed")
        t, p, R, v, w, f = (np.array(column) for column in zip(*self._rows, strict=True))
        demo = Demonstration(
            demo_id=demo_id,
            time_s=t,
            p_world_probe_m=p,
            R_world_probe=R,
            v_world_probe_m_s=v,
            w_world_probe_rad_s=w,
            wrench_world=f,
            provenance=provenance,
            sample_rate_hz=self.sample_rate_hz,
            frames=frames or FrameNames(),
        )
        demo.validate(self.sample_rate_hz)
        return demo
