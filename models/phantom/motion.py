"""The patient's motion over time: breathing, a slow sway and one sudden movement.

The motion is a rigid translation of the whole patient (skin, spine, ribs; the prone back rises and falls with
respiration and the spine goes with it) in frame P, as a function of the simulated world's clock ``t_s``:

- **breathing** — posterior (+z) ``(amplitude/2) · sin(2π f t + phase)``: ``amplitude_mm`` is the peak-to-peak
  rise of the back (issue 13's range for quiet breathing at the skin, 2–6 mm, is the seeded default),
  ``f = rate_per_min / 60`` (12–20 breaths/min at rest);
- **sway** — lateral (+x) ``amplitude · sin(2π t / period)``, a slow drift of the trunk on the table;
- **sudden movement** — a posterior step of ``amplitude_mm`` (+ towards the probe) with a half-cosine profile over
  ``duration_s`` starting at ``at_s``, held afterwards (the patient shifts and stays).

``T_patient_moved(t)`` maps points of the moved body (the phantom as built) into P: the simulated world uses it
for the skin the probe touches and for the pose it images from. Nothing on the system side sees it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.phantom.spec import PhantomSpec

_EZ = np.array([0.0, 0.0, 1.0])
_EX = np.array([1.0, 0.0, 0.0])


@dataclass(frozen=True)
class Breathing:
    amplitude_mm: float  # peak to peak, posterior
    rate_per_min: float
    phase_rad: float

    @property
    def frequency_hz(self) -> float:
        return self.rate_per_min / 60.0

    def rise_mm(self, t_s: float) -> float:
        return 0.5 * self.amplitude_mm * float(np.sin(2.0 * np.pi * self.frequency_hz * t_s + self.phase_rad))

    def rise_rate_mm_s(self, t_s: float) -> float:
        w = 2.0 * np.pi * self.frequency_hz
        return 0.5 * self.amplitude_mm * w * float(np.cos(w * t_s + self.phase_rad))


@dataclass(frozen=True)
class Sway:
    amplitude_mm: float  # lateral, zero to peak
    period_s: float

    def shift_mm(self, t_s: float) -> float:
        return self.amplitude_mm * float(np.sin(2.0 * np.pi * t_s / self.period_s))

    def shift_rate_mm_s(self, t_s: float) -> float:
        w = 2.0 * np.pi / self.period_s
        return self.amplitude_mm * w * float(np.cos(w * t_s))


@dataclass(frozen=True)
class SuddenMovement:
    at_s: float
    amplitude_mm: float  # posterior, + towards the probe
    duration_s: float

    def rise_mm(self, t_s: float) -> float:
        u = min(max((t_s - self.at_s) / self.duration_s, 0.0), 1.0)
        return self.amplitude_mm * (1.0 - float(np.cos(np.pi * u))) / 2.0

    def rise_rate_mm_s(self, t_s: float) -> float:
        u = (t_s - self.at_s) / self.duration_s
        if u <= 0.0 or u >= 1.0:
            return 0.0
        return self.amplitude_mm * np.pi / (2.0 * self.duration_s) * float(np.sin(np.pi * u))


@dataclass(frozen=True)
class PatientMotion:
    """The patient's rigid motion in frame P over the world's time (see the module docstring)."""

    breathing: Breathing | None
    sway: Sway | None
    sudden: SuddenMovement | None

    @classmethod
    def from_spec(cls, spec: PhantomSpec) -> PatientMotion:
        """Resolve the spec's motion; breathing values the spec leaves out are drawn from the phantom's seed."""
        breathing = None
        if spec.breathing is not None:
            rng = np.random.default_rng(np.random.SeedSequence([spec.seed, 0xB8EA]))
            amplitude, rate, phase = rng.uniform(2.0, 6.0), rng.uniform(12.0, 20.0), rng.uniform(0.0, 2.0 * np.pi)
            b = spec.breathing
            breathing = Breathing(
                amplitude_mm=float(amplitude if b.amplitude_mm is None else b.amplitude_mm),
                rate_per_min=float(rate if b.rate_per_min is None else b.rate_per_min),
                phase_rad=float(phase if b.phase_deg is None else np.radians(b.phase_deg)),
            )
        sway = None if spec.sway is None else Sway(spec.sway.amplitude_mm, spec.sway.period_s)
        s = spec.sudden_movement
        sudden = None if s is None else SuddenMovement(s.at_s, s.amplitude_mm, s.duration_s)
        return cls(breathing, sway, sudden)

    @property
    def is_still(self) -> bool:
        return self.breathing is None and self.sway is None and self.sudden is None

    def displacement_mm(self, t_s: float) -> np.ndarray:
        """(3,) translation of the body in P at ``t_s`` [mm]."""
        rise = (self.breathing.rise_mm(t_s) if self.breathing else 0.0) + (
            self.sudden.rise_mm(t_s) if self.sudden else 0.0
        )
        shift = self.sway.shift_mm(t_s) if self.sway else 0.0
        return rise * _EZ + shift * _EX

    def velocity_mm_s(self, t_s: float) -> np.ndarray:
        """(3,) its time derivative [mm/s]."""
        rise = (self.breathing.rise_rate_mm_s(t_s) if self.breathing else 0.0) + (
            self.sudden.rise_rate_mm_s(t_s) if self.sudden else 0.0
        )
        shift = self.sway.shift_rate_mm_s(t_s) if self.sway else 0.0
        return rise * _EZ + shift * _EX

    def displacement_m(self, t_s: float) -> np.ndarray:
        return self.displacement_mm(t_s) / 1000.0

    def velocity_m_s(self, t_s: float) -> np.ndarray:
        return self.velocity_mm_s(t_s) / 1000.0

    def T_patient_moved(self, t_s: float) -> np.ndarray:
        """(4, 4) [m]: points of the body as built -> where they are in P at ``t_s``."""
        T = np.eye(4)
        T[:3, 3] = self.displacement_m(t_s)
        return T

    def to_json(self) -> dict[str, object]:
        """The resolved motion for ``truth.json``."""
        b, w, s = self.breathing, self.sway, self.sudden
        return {
            "model": "rigid translation of the whole patient in P",
            "breathing": None
            if b is None
            else {
                "amplitude_mm": round(b.amplitude_mm, 4),
                "rate_per_min": round(b.rate_per_min, 4),
                "phase_deg": round(float(np.degrees(b.phase_rad)), 4),
            },
            "sway": None if w is None else {"amplitude_mm": w.amplitude_mm, "period_s": w.period_s},
            "sudden_movement": None
            if s is None
            else {"at_s": s.at_s, "amplitude_mm": s.amplitude_mm, "duration_s": s.duration_s},
        }
