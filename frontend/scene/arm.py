"""The arm as the scene draws it: the URDF's visual meshes placed by pinocchio's forward kinematics.

Telemetry carries the probe's pose, not the joint angles, so the arm's configuration is recovered by the same
damped least-squares IK the controller uses (``ArmModel.inverse_kinematics``), warm-started from the previous
answer: a few iterations (~0.1 ms) per drawn pose, on the scene's thread, never on the control loop's.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pinocchio as pin
import trimesh

from controller.dynamics import ArmModel
from controller.robots.assets import XARM6_PROBE_URDF

FloatArray = npt.NDArray[np.float64]
Q_HOME_RAD = np.array([0.0, -0.12, -0.85, 0.0, -0.61, -3.14])  # the board experiment's elbow-up IK seed


@dataclass(frozen=True)
class LinkMesh:
    """One visual of the URDF: its mesh in the link's frame (origin applied), and the link's frame name."""

    name: str
    link: str
    vertices: npt.NDArray[np.float32]  # (V, 3) [m]
    faces: npt.NDArray[np.uint32]  # (F, 3)
    color: tuple[int, int, int]


def _origin(element: ET.Element | None) -> FloatArray:
    T = np.eye(4)
    if element is None:
        return T
    xyz = [float(v) for v in element.get("xyz", "0 0 0").split()]
    rpy = [float(v) for v in element.get("rpy", "0 0 0").split()]
    T[:3, :3] = pin.rpy.rpyToMatrix(*rpy)
    T[:3, 3] = xyz
    return T


def _geometry(geometry: ET.Element, folder: Path) -> trimesh.Trimesh | None:
    mesh, box, cylinder = geometry.find("mesh"), geometry.find("box"), geometry.find("cylinder")
    if mesh is not None:
        loaded = trimesh.load_mesh(folder / mesh.get("filename", ""), process=True)  # merges STL duplicates
        return loaded if isinstance(loaded, trimesh.Trimesh) else None
    if box is not None:
        return trimesh.creation.box(extents=[float(v) for v in box.get("size", "0 0 0").split()])
    if cylinder is not None:
        radius, length = float(cylinder.get("radius", 0)), float(cylinder.get("length", 0))
        return trimesh.creation.cylinder(radius=radius, height=length)
    return None


def load_visuals(urdf: Path = XARM6_PROBE_URDF) -> list[LinkMesh]:
    """Every ``<visual>`` of the URDF as a mesh in its link's frame (meshes are relative to the URDF's folder)."""
    out = []
    for link in ET.parse(urdf).getroot().iter("link"):
        for k, visual in enumerate(link.iter("visual")):
            geometry = visual.find("geometry")
            mesh = _geometry(geometry, urdf.parent) if geometry is not None else None
            if mesh is None:
                continue
            mesh.apply_transform(_origin(visual.find("origin")))
            name = link.get("name", "link")
            color = (40, 40, 48) if name == "probe" else (120, 128, 140) if name == "ft_sensor" else (225, 228, 232)
            out.append(
                LinkMesh(
                    name=f"{name}_{k}",
                    link=name,
                    vertices=np.asarray(mesh.vertices, dtype=np.float32),
                    faces=np.asarray(mesh.faces, dtype=np.uint32),
                    color=color,
                )
            )
    return out


class ArmPose:
    """Link placements for a probe pose: IK (warm-started) then forward kinematics of each link's frame."""

    def __init__(self, base_xyz_m: tuple[float, float, float], links: list[str]) -> None:
        self.model = ArmModel(base_xyz_m=base_xyz_m)
        self._frame_ids = {name: self.model.model.getFrameId(name) for name in links}
        self.q_rad = Q_HOME_RAD.copy()

    def solve(self, T_world_probe: FloatArray) -> bool:
        """Move to the configuration that puts the probe tip at ``T_world_probe``; False if IK did not converge."""
        ik = self.model.inverse_kinematics(T_world_probe, self.q_rad, tolerance=1e-6, max_iterations=60)
        if ik.position_error_m < 5e-3:
            self.q_rad = ik.q_rad
        return ik.converged

    def placements(self) -> dict[str, FloatArray]:
        """(4, 4) world pose of each link's frame at the current configuration."""
        model, data = self.model.model, self.model.data
        pin.framesForwardKinematics(model, data, self.q_rad)
        return {name: data.oMf[fid].homogeneous.copy() for name, fid in self._frame_ids.items()}
