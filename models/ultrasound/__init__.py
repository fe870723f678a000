"""Simulated linear ultrasound probe: B-mode frames from a probe pose in a phantom.

See :mod:`models.ultrasound.geometry` for the probe frame and the pixel ↔ probe-frame map, and
:mod:`models.ultrasound.simulator` for how an image is formed. Use::

    sim = UltrasoundSimulator(phantom)                    # once per phantom (~2 s the first time: speckle)
    frame = sim.render(T_patient_probe, contact_force_n)  # (4, 4) [m] in frame P, [N]
    frame.image            # (480, 640) uint8
    frame.spinous          # SpinousTruth | None (pixel position of the spinous process in the plane)
"""

from models.ultrasound.frame import SP_VISIBLE_HALF_WIDTH_MM, SpinousTruth, UltrasoundFrame
from models.ultrasound.geometry import ProbeGeometry
from models.ultrasound.poses import probe_pose_on_skin, probe_pose_on_skin_m, skin_frame
from models.ultrasound.simulator import UltrasoundConfig, UltrasoundSimulator

__all__ = [
    "SP_VISIBLE_HALF_WIDTH_MM",
    "ProbeGeometry",
    "SpinousTruth",
    "UltrasoundConfig",
    "UltrasoundFrame",
    "UltrasoundSimulator",
    "probe_pose_on_skin",
    "probe_pose_on_skin_m",
    "skin_frame",
]
