"""Soft tissue over the spine: layer thicknesses and the contact stiffness/damping a probe feels.

Layers below the skin (measured along the patient's −z from the skin): dermis (2 mm, bright), subcutaneous fat
(thickness from BMI), the thoracolumbar fascia (a bright line), then paraspinal muscle down to bone.

Contact model (linear spring–damper for the robot simulation, the probe's 80 × 15 mm face pressed on the back).
Each tissue column under the face is a series of a fat and a muscle layer, each a bonded thin layer of
stiffness ``k = shape · E · area / thickness`` (shape factor 3 for a thin, nearly incompressible layer bonded
to bone; E_fat = 20 kPa, E_muscle = 60 kPa, the range of in-vivo indentation moduli of relaxed back tissue).
The face is split into the *ridge* strip (20 mm wide over the spinous processes, tissue ``tissue_depth_mm``
thick) and the *paraspinal* strips (60 mm, tissue 20 mm thicker, down to the laminae) acting in parallel:
the ridge is stiffer per unit area (thinner tissue over bone), the sides carry most of the area. For the
default 20 mm / BMI 21 this gives ≈ 5.1 kN/m; 10 mm / BMI 19 ≈ 8.0 kN/m; 40 mm / BMI 32 ≈ 2.6 kN/m.
Damping ``c = k · tau`` with tau = 30 ms, the fast viscoelastic relaxation time of soft tissue.
"""

from __future__ import annotations

from dataclasses import dataclass

PROBE_FACE_M = (0.080, 0.015)  # aperture × elevation of the linear probe
_E_FAT_PA = 20e3
_E_MUSCLE_PA = 60e3
_SHAPE = 3.0
_RIDGE_WIDTH_M = 0.020
_PARASPINAL_EXTRA_M = 0.020
_TAU_S = 0.030


@dataclass(frozen=True)
class TissueLayers:
    """Thicknesses below the skin [mm]."""

    tissue_depth_mm: float  # skin -> spinous-process tip
    dermis_mm: float
    fat_mm: float  # includes the dermis

    @classmethod
    def from_spec(cls, tissue_depth_mm: float, bmi: float) -> TissueLayers:
        fat = min(max(1.0 + 0.9 * (bmi - 17.0), 2.5), 0.6 * tissue_depth_mm)
        return cls(tissue_depth_mm=tissue_depth_mm, dermis_mm=2.0, fat_mm=fat)


@dataclass(frozen=True)
class ContactModel:
    """Spring–damper of the back under the probe face; see the module docstring for the derivation."""

    stiffness_n_m: float
    damping_n_s_m: float
    ridge_stiffness_n_m: float
    paraspinal_stiffness_n_m: float

    @classmethod
    def from_layers(cls, layers: TissueLayers) -> ContactModel:
        elevation_m = PROBE_FACE_M[1]
        fat_m = layers.fat_mm / 1000.0

        def column(width_m: float, depth_m: float) -> float:
            area = width_m * elevation_m
            muscle_m = max(depth_m - fat_m, 1e-3)
            return 1.0 / (fat_m / (_SHAPE * _E_FAT_PA * area) + muscle_m / (_SHAPE * _E_MUSCLE_PA * area))

        depth_m = layers.tissue_depth_mm / 1000.0
        ridge = column(_RIDGE_WIDTH_M, depth_m)
        sides = column(PROBE_FACE_M[0] - _RIDGE_WIDTH_M, depth_m + _PARASPINAL_EXTRA_M)
        k = ridge + sides
        return cls(stiffness_n_m=k, damping_n_s_m=k * _TAU_S, ridge_stiffness_n_m=ridge, paraspinal_stiffness_n_m=sides)
