"""The approval's speed check: the damping ratio's speed gain, and schedules it accepts and refuses."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import impulse, lti

from controller.impedance.back import ParametricBack
from controller.impedance.errors import ImpedanceConfigError
from controller.impedance.expert import SimulatedExpert
from controller.impedance.fit import FitConfig, fit_gains
from controller.impedance.gains import GainRanges
from controller.impedance.schedule import GainSchedule
from controller.impedance.speed import check_schedule, speed_gain


@pytest.mark.parametrize("zeta", [0.25, 0.5, 0.7, 0.9, 1.0, 1.5])
def test_speed_gain_is_the_l1_norm_of_the_modes_impulse_response(zeta: float) -> None:
    omega = 25.0
    t = np.linspace(0.0, 4.0, 400_001)
    _, h = impulse(lti([omega**2], [1.0, 2 * zeta * omega, omega**2]), T=t)
    assert speed_gain(zeta) == pytest.approx(np.trapezoid(np.abs(h), t), rel=1e-3)


def _isotropic(k_n_m: float, zeta: float, mass: float = 2.0) -> GainSchedule:
    d = 2 * zeta * np.sqrt(mass * k_n_m)
    row = np.stack([k_n_m * np.eye(3), d * np.eye(3), 8.0 * np.eye(3), 2 * np.sqrt(0.02 * 8.0) * np.eye(3)])
    ranges = GainRanges(damping_ratio=(0.2, 1.5))
    return GainSchedule(np.array([0.0, 1.0]), np.stack([row, row]), np.array([0.0, 1.0]), ranges)


def test_a_critically_damped_schedule_passes_with_the_reference_speed_as_its_peak() -> None:
    check = check_schedule(_isotropic(2000.0, 1.0))
    assert check.ok and check.speed_gain == 1.0 and check.peak_speed_mm_s == pytest.approx(8.0)


def test_an_underdamped_schedule_is_refused_naming_its_speed_and_the_allowed_range() -> None:
    check = check_schedule(_isotropic(2000.0, 0.4))
    assert not check.ok
    assert check.peak_speed_mm_s == pytest.approx(8.0 * speed_gain(0.4)) and check.peak_speed_mm_s > 9.5
    assert check.allowed_mm_s == pytest.approx(9.5)
    assert "damping ratio 0.400" in check.detail


def test_a_model_from_four_demonstrations_passes_and_one_fitted_underdamped_does_not() -> None:
    demos = SimulatedExpert(back=ParametricBack(), seed=0).demonstrations(4)
    accepted = check_schedule(fit_gains(demos).schedule)
    assert accepted.ok and 0.7 <= accepted.damping_ratio < 1.0
    loose = FitConfig(ranges=GainRanges(damping_ratio=(0.3, 0.5)))  # a fit allowed to be lightly damped
    refused = check_schedule(fit_gains(demos, loose).schedule)
    assert not refused.ok and refused.damping_ratio < 0.55


def test_bad_arguments_are_refused() -> None:
    with pytest.raises(ImpedanceConfigError, match="reference_speed_mm_s=0"):
        check_schedule(_isotropic(800.0, 1.0), reference_speed_mm_s=0.0)
    with pytest.raises(ImpedanceConfigError, match="damping_ratio=0"):
        speed_gain(0.0)
