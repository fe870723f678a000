"""Probe poses on a phantom's back: the pose a careful sonographer would hold, plus deliberate tilts.

``probe_pose_on_skin`` puts the face centre over (x, y) with the probe axis along the inward skin normal
(averaged over the footprint), probe y towards the head, then lets the flat face rest on the highest skin
under its 80 × 15 mm footprint and presses it ``press_mm`` further in (the tissue indentation a contact force
causes: ``press = force / contact_stiffness``). Tilts are applied about the face centre, in the probe frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from models.phantom import Phantom
from models.phantom.shapes import rot_x, rot_y, rot_z
from models.ultrasound.geometry import ProbeGeometry


def skin_frame(phantom: Phantom, x_mm: float, y_mm: float, geometry: ProbeGeometry | None = None) -> np.ndarray:
    """(3, 3) probe axes in P for an untilted probe over (x, y): z = inward normal, y cranial, x = y × z."""
    g = geometry or ProbeGeometry()
    half = g.aperture_mm / 2.0
    xs = x_mm + np.array([-half, -half / 2, 0.0, half / 2, half])
    n = phantom.skin.normal(xs, np.full_like(xs, y_mm)).mean(axis=0)
    z = -n / np.linalg.norm(n)
    y = np.array([0.0, 1.0, 0.0]) - z[1] * z
    y /= np.linalg.norm(y)
    return np.column_stack([np.cross(y, z), y, z])


def probe_pose_on_skin(
    phantom: Phantom,
    x_mm: float,
    y_mm: float,
    *,
    tilt_lateral_deg: float = 0.0,
    tilt_elevation_deg: float = 0.0,
    yaw_deg: float = 0.0,
    press_mm: float = 0.0,
    geometry: ProbeGeometry | None = None,
) -> np.ndarray:
    """``T_patient_probe`` (4, 4) [m] with the face resting on the skin over (x_mm, y_mm).

    ``tilt_lateral_deg`` turns about probe y (lifts one end of the aperture), ``tilt_elevation_deg`` about probe x
    (beam leaning cranially for > 0), ``yaw_deg`` about probe z.
    """
    g = geometry or ProbeGeometry()
    R = (
        skin_frame(phantom, x_mm, y_mm, g)
        @ rot_y(np.radians(tilt_lateral_deg))
        @ rot_x(np.radians(-tilt_elevation_deg))
        @ rot_z(np.radians(yaw_deg))
    )
    centre = np.array([x_mm, y_mm, float(phantom.skin.height_mm(x_mm, y_mm))])
    a = np.linspace(-g.aperture_mm / 2.0, g.aperture_mm / 2.0, 17)
    b = np.linspace(-g.elevation_mm / 2.0, g.elevation_mm / 2.0, 3)
    A, B = np.meshgrid(a, b)
    face = centre + A.ravel()[:, None] * R[:, 0] + B.ravel()[:, None] * R[:, 1]
    above = phantom.skin.height_mm(face[:, 0], face[:, 1]) - face[:, 2]  # skin above the face plane, along z_P
    lift_mm = float(np.max(above)) / max(abs(R[2, 2]), 0.2)
    centre = centre - (lift_mm - press_mm) * R[:, 2]
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = centre / 1000.0
    return T


def indentation_mm(phantom: Phantom, force_n: float) -> float:
    """How far a contact force presses the probe into the phantom's tissue [mm]: force / contact stiffness."""
    return force_n / phantom.contact_stiffness_n_m * 1000.0


def probe_pose_pressed(
    phantom: Phantom,
    x_mm: float,
    y_mm: float,
    force_n: float,
    tilts_deg: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
) -> np.ndarray:
    """:func:`probe_pose_on_skin` pressed in by ``force_n`` and tilted by ``tilts_deg`` = (lateral, elevation, yaw)."""
    lateral, elevation, yaw = (float(t) for t in tilts_deg)
    return probe_pose_on_skin(
        phantom,
        x_mm,
        y_mm,
        tilt_lateral_deg=lateral,
        tilt_elevation_deg=elevation,
        yaw_deg=yaw,
        press_mm=indentation_mm(phantom, force_n),
    )


def probe_pose_on_skin_m(
    phantom: Phantom,
    x_m: float,
    y_m: float,
    *,
    tilt_lateral_rad: float = 0.0,
    tilt_elevation_rad: float = 0.0,
    yaw_rad: float = 0.0,
    press_m: float = 0.0,
) -> np.ndarray:
    """SI twin of :func:`probe_pose_on_skin` for the robot side: (x, y) [m], angles [rad], press [m]."""
    return probe_pose_on_skin(
        phantom,
        x_m * 1000.0,
        y_m * 1000.0,
        tilt_lateral_deg=float(np.degrees(tilt_lateral_rad)),
        tilt_elevation_deg=float(np.degrees(tilt_elevation_rad)),
        yaw_deg=float(np.degrees(yaw_rad)),
        press_mm=press_m * 1000.0,
    )
