"""Change of a quantity over a trailing time window, for rates that one noisy sample must not decide."""

from __future__ import annotations

from collections import deque


class WindowedDifference:
    """Keeps (time, value) samples and answers (value_now - value_then) / (t_now - t_then), t_now - t_then >= window.

    Holds only the samples inside the window plus one older, so the cost per sample is O(1) amortised.
    """

    __slots__ = ("_samples", "window_s")

    def __init__(self, window_s: float, max_samples: int = 4096) -> None:
        self.window_s = window_s
        self._samples: deque[tuple[float, float]] = deque(maxlen=max_samples)

    def clear(self) -> None:
        self._samples.clear()

    def push(self, time_s: float, value: float) -> float | None:
        """Add a sample; return the rate over the window [unit/s], or None until the window has filled."""
        samples = self._samples
        samples.append((time_s, value))
        while len(samples) >= 2 and time_s - samples[1][0] >= self.window_s:
            samples.popleft()
        t_then, v_then = samples[0]
        dt = time_s - t_then
        if dt < self.window_s or dt <= 0.0:
            return None
        return (value - v_then) / dt


class WindowedDisplacement:
    """Speed of a point from its displacement over a trailing window [m/s]; differencing one tick is too noisy."""

    __slots__ = ("_samples", "window_s")

    def __init__(self, window_s: float, max_samples: int = 4096) -> None:
        self.window_s = window_s
        self._samples: deque[tuple[float, float, float, float]] = deque(maxlen=max_samples)

    def clear(self) -> None:
        self._samples.clear()

    def push(self, time_s: float, x: float, y: float, z: float) -> float | None:
        moved = self.push_displacement(time_s, x, y, z)
        if moved is None:
            return None
        dx, dy, dz, dt = moved
        return float((dx * dx + dy * dy + dz * dz) ** 0.5 / dt)

    def push_displacement(
        self, time_s: float, x: float, y: float, z: float
    ) -> tuple[float, float, float, float] | None:
        """Add a sample; return the displacement over the window and its duration (dx, dy, dz [m], dt [s]), or None
        until the window has filled."""
        samples = self._samples
        samples.append((time_s, x, y, z))
        while len(samples) >= 2 and time_s - samples[1][0] >= self.window_s:
            samples.popleft()
        t0, x0, y0, z0 = samples[0]
        dt = time_s - t0
        if dt < self.window_s or dt <= 0.0:
            return None
        return x - x0, y - y0, z - z0, dt
