"""Simulator parameters outside their physical ranges: a clear error naming the field, the value and the range."""

from __future__ import annotations

import pytest

from models.errors import AcousticParameterError, ModelsError
from models.phantom import Phantom
from models.ultrasound import ProbeGeometry, UltrasoundConfig, UltrasoundSimulator
from models.ultrasound.acoustics import TISSUES, reflection_coefficient


@pytest.mark.parametrize(
    ("field", "value", "allowed"),
    [
        ("attenuation_db_per_cm_mhz", -0.1, "[0.0, 5.0]"),
        ("focus_mm", 70.0, "(0.0, 60.0]"),
        ("focus_mm", 0.0, "(0.0, 60.0]"),
        ("bandwidth_fraction", 0.0, "(0.0, 1.5]"),
        ("bandwidth_fraction", 1.6, "(0.0, 1.5]"),
        ("frequency_mhz", 0.5, "[1.0, 20.0]"),
        ("frequency_mhz", 25.0, "[1.0, 20.0]"),
        ("rx_f_number", 0.1, "[0.5, 10.0]"),
        ("dynamic_range_db", 0.0, "(0.0, 120.0]"),
        ("tgc_fraction", 1.2, "[0.0, 1.0]"),
        ("tx_elements", 0, "[1.0, 128.0]"),
        ("reverberation_db", 3.0, "[-80.0, 0.0]"),
    ],
)
def test_out_of_range_parameter_names_field_value_and_range(field: str, value: float, allowed: str) -> None:
    with pytest.raises(AcousticParameterError) as err:
        UltrasoundConfig(model="physics", **{field: value})
    msg = str(err.value)
    assert field in msg and repr(value) in msg and allowed in msg
    assert isinstance(err.value, ModelsError) and isinstance(err.value, ValueError)


def test_unknown_model_is_refused() -> None:
    with pytest.raises(AcousticParameterError, match=r"model='ray'.*legacy, physics"):
        UltrasoundConfig(model="ray")


def test_focus_beyond_a_shallower_probe_image_is_refused(phantom: Phantom) -> None:
    with pytest.raises(AcousticParameterError, match=r"focus_mm=35\.0.*0\.0, 30\.0"):
        UltrasoundSimulator(phantom, UltrasoundConfig(focus_mm=35.0), ProbeGeometry(height_px=240))


def test_reflection_coefficient_normal_and_total() -> None:
    m, b = TISSUES["muscle"], TISSUES["bone"]
    normal = reflection_coefficient(m.impedance_mrayl, b.impedance_mrayl, m.speed_m_s, b.speed_m_s, 1.0)
    assert normal == pytest.approx((b.impedance_mrayl - m.impedance_mrayl) / (b.impedance_mrayl + m.impedance_mrayl))
    assert reflection_coefficient(m.impedance_mrayl, b.impedance_mrayl, m.speed_m_s, b.speed_m_s, 0.8) == 1.0
