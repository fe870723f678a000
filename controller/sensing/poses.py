"""The probe's recent poses, so that an image is placed where the probe was when it was taken.

An image stamped ``t`` by its source was taken at ``t − lag`` (the probe's temporal calibration); the control loop
records every tick's probe pose and F/T reading here, and ``at(t − lag)`` interpolates between the two ticks
around that instant (position linearly, orientation along the geodesic).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from controller.errors import SensingError
from controller.types import FloatArray


@dataclass(frozen=True)
class PoseSample:
    time_s: float
    T_world_probe: FloatArray  # (4, 4)
    wrench_world: FloatArray  # (6,) [N, N·m], the F/T reading (``Observation.wrench_world``)

    @property
    def pressing_force_n(self) -> float:
        return float(-self.T_world_probe[:3, 2] @ self.wrench_world[:3])


class PoseHistory:
    """A ring buffer of the last ``capacity`` ticks (at 1 kHz the default keeps 2 s: longer than any image lag)."""

    def __init__(self, capacity: int = 2000) -> None:
        self.capacity = capacity
        self._t = np.full(capacity, -np.inf)
        self._T = np.zeros((capacity, 4, 4))
        self._w = np.zeros((capacity, 6))
        self._count = 0

    def append(self, time_s: float, T_world_probe: FloatArray, wrench_world: FloatArray) -> None:
        i = self._count % self.capacity
        self._t[i] = time_s
        self._T[i] = T_world_probe
        self._w[i] = wrench_world
        self._count += 1

    @property
    def span_s(self) -> tuple[float, float]:
        if self._count == 0:
            return (np.inf, -np.inf)
        last = (self._count - 1) % self.capacity
        first = 0 if self._count <= self.capacity else self._count % self.capacity
        return float(self._t[first]), float(self._t[last])

    def at(self, time_s: float) -> PoseSample:
        """The pose at ``time_s``; raises ``SensingError`` if that instant is not (or no longer) in the buffer."""
        first_s, last_s = self.span_s
        if not first_s - 1e-9 <= time_s <= last_s + 1e-9:
            raise SensingError(
                f"no probe pose at t = {time_s:.3f} s (poses kept for {first_s:.3f}–{last_s:.3f} s): the image is "
                "older than the pose history or from the future; check the probe's temporal calibration"
            )
        n = min(self._count, self.capacity)
        order = np.argsort(self._t[:n]) if self._count > self.capacity else np.arange(n)
        times = self._t[:n][order]
        k = int(np.searchsorted(times, time_s, side="right")) - 1
        k = min(max(k, 0), n - 2) if n > 1 else 0
        i0 = int(order[k])
        if n == 1:
            return PoseSample(float(times[0]), self._T[i0].copy(), self._w[i0].copy())
        i1 = int(order[k + 1])
        t0, t1 = self._t[i0], self._t[i1]
        s = 0.0 if t1 <= t0 else min(max((time_s - t0) / (t1 - t0), 0.0), 1.0)
        T0, T1 = self._T[i0], self._T[i1]
        T = np.eye(4)
        T[:3, 3] = (1 - s) * T0[:3, 3] + s * T1[:3, 3]
        T[:3, :3] = T0[:3, :3] @ pin.exp3(s * pin.log3(T0[:3, :3].T @ T1[:3, :3]))
        return PoseSample(time_s, T, (1 - s) * self._w[i0] + s * self._w[i1])
