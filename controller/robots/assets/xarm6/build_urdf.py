"""Regenerate ``xarm6_probe.urdf`` from the xArm 6 URDF that ships with pybullet_data (see README.md here).

Run: ``.venv/bin/python -m controller.robots.assets.xarm6.build_urdf``. The output is committed; this script
records exactly how it was derived, so the fix can be reviewed and repeated.
"""

from __future__ import annotations

import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pybullet_data

HERE = Path(__file__).resolve().parent
SOURCE = Path(pybullet_data.getDataPath()) / "xarm" / "xarm6_robot.urdf"
SOURCE_MESHES = Path(pybullet_data.getDataPath()) / "xarm" / "xarm_description" / "meshes" / "xarm6"

# Links whose inertia tensors violate the triangle inequality in the source file.
LINKS_TO_FIX = ("link2", "link3")
TRIANGLE_MARGIN = 0.01  # the repaired smallest principal moment exceeds the bound by 1 % of the largest

# F/T sensor (Robotiq FT300: Ø75 mm x 37.5 mm, 300 g) and the linear probe with its holder
# (Sonoptek-class linear probe, face 80 mm x 15 mm, 250 g with holder, 120 mm from sensor face to probe face).
FT_SENSOR = {"mass": 0.300, "length": 0.0375, "radius": 0.0375}
PROBE = {"mass": 0.250, "length": 0.120, "face_x": 0.080, "face_y": 0.015}


def repaired_inertia(inertia: np.ndarray) -> np.ndarray:
    """Raise the smallest principal moment just enough that I1 + I2 >= I3 holds; keep the principal axes."""
    eigenvalues, axes = np.linalg.eigh(inertia)
    i1, i2, i3 = eigenvalues
    if i1 + i2 >= i3:
        return inertia
    eigenvalues[0] = i3 - i2 + TRIANGLE_MARGIN * i3
    return axes @ np.diag(eigenvalues) @ axes.T


def _inertia_of(element: ET.Element) -> np.ndarray:
    a = {k: float(element.attrib[k]) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    return np.array([[a["ixx"], a["ixy"], a["ixz"]], [a["ixy"], a["iyy"], a["iyz"]], [a["ixz"], a["iyz"], a["izz"]]])


def _set_inertia(element: ET.Element, inertia: np.ndarray) -> None:
    for key, (i, j) in {
        "ixx": (0, 0),
        "ixy": (0, 1),
        "ixz": (0, 2),
        "iyy": (1, 1),
        "iyz": (1, 2),
        "izz": (2, 2),
    }.items():
        element.attrib[key] = f"{inertia[i, j]:.9g}"


def _cylinder_inertia(mass: float, radius: float, length: float) -> dict[str, float]:
    side = mass * (3 * radius**2 + length**2) / 12
    return {"ixx": side, "iyy": side, "izz": mass * radius**2 / 2}


def _box_inertia(mass: float, x: float, y: float, z: float) -> dict[str, float]:
    return {"ixx": mass * (y**2 + z**2) / 12, "iyy": mass * (x**2 + z**2) / 12, "izz": mass * (x**2 + y**2) / 12}


def _link(name: str, mass: float, com_z: float, inertia: dict[str, float], geometry: ET.Element | None) -> ET.Element:
    link = ET.Element("link", name=name)
    if geometry is not None:
        for tag in ("visual", "collision"):
            shape = ET.SubElement(link, tag)
            ET.SubElement(shape, "origin", xyz=f"0 0 {com_z:.6g}", rpy="0 0 0")
            shape.append(geometry)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=f"0 0 {com_z:.6g}", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=f"{mass:.6g}")
    attributes = {"ixy": "0", "ixz": "0", "iyz": "0"} | {k: f"{v:.9g}" for k, v in inertia.items()}
    ET.SubElement(inertial, "inertia", attributes)
    return link


def _fixed_joint(name: str, parent: str, child: str, z: float) -> ET.Element:
    joint = ET.Element("joint", name=name, type="fixed")
    ET.SubElement(joint, "parent", link=parent)
    ET.SubElement(joint, "child", link=child)
    ET.SubElement(joint, "origin", xyz=f"0 0 {z:.6g}", rpy="0 0 0")
    return joint


def build(robot: ET.Element) -> ET.Element:
    for element in list(robot):
        if element.tag in ("gazebo", "transmission"):
            robot.remove(element)
    for link in robot.findall("link"):
        inertia_element = link.find("inertial/inertia")
        if link.attrib["name"] in LINKS_TO_FIX and inertia_element is not None:
            _set_inertia(inertia_element, repaired_inertia(_inertia_of(inertia_element)))
        for mesh in link.iter("mesh"):
            mesh.attrib["filename"] = mesh.attrib["filename"].replace("package://xarm_description/", "")
    for dynamics in robot.iter("dynamics"):
        # Joint damping/friction removed: PyBullet and pinocchio would model them differently.
        dynamics.attrib.update(damping="0", friction="0")

    sensor_geometry = ET.Element("geometry")
    ET.SubElement(sensor_geometry, "cylinder", radius=str(FT_SENSOR["radius"]), length=str(FT_SENSOR["length"]))
    robot.append(
        _link(
            "ft_sensor",
            FT_SENSOR["mass"],
            FT_SENSOR["length"] / 2,
            _cylinder_inertia(FT_SENSOR["mass"], FT_SENSOR["radius"], FT_SENSOR["length"]),
            sensor_geometry,
        )
    )
    robot.append(_fixed_joint("flange_to_ft_sensor", "link6", "ft_sensor", 0.0))

    probe_geometry = ET.Element("geometry")
    ET.SubElement(probe_geometry, "box", size=f"{PROBE['face_x']} {PROBE['face_y']} {PROBE['length']}")
    robot.append(
        _link(
            "probe",
            PROBE["mass"],
            PROBE["length"] / 2,
            _box_inertia(PROBE["mass"], PROBE["face_x"], PROBE["face_y"], PROBE["length"]),
            probe_geometry,
        )
    )
    # The F/T sensor measures the wrench across this joint (PyBullet's joint force/torque sensor).
    robot.append(_fixed_joint("ft_sensor_joint", "ft_sensor", "probe", FT_SENSOR["length"]))
    robot.append(_link("probe_tip", 0.0, 0.0, {"ixx": 0.0, "iyy": 0.0, "izz": 0.0}, None))
    robot.append(_fixed_joint("probe_tip_joint", "probe", "probe_tip", PROBE["length"]))
    return robot


def main() -> None:
    root = ET.parse(SOURCE).getroot()
    if root is None:
        raise SystemExit(f"{SOURCE} has no root element")
    robot = build(root)
    robot.attrib["name"] = "xarm6_probe"
    ET.indent(robot, space="  ")
    header = (
        "<?xml version='1.0' encoding='utf-8'?>\n"
        "<!-- Generated by controller/robots/assets/xarm6/build_urdf.py from pybullet_data's xarm/xarm6_robot.urdf "
        "(UFACTORY xarm_ros, BSD-3-Clause). See README.md beside this file. Do not edit by hand. -->\n"
    )
    (HERE / "xarm6_probe.urdf").write_text(header + ET.tostring(robot, encoding="unicode") + "\n")
    for kind in ("collision", "visual"):
        target = HERE / "meshes" / "xarm6" / kind
        target.mkdir(parents=True, exist_ok=True)
        for mesh in (SOURCE_MESHES / kind).iterdir():
            shutil.copy(mesh, target / mesh.name)


if __name__ == "__main__":
    main()
