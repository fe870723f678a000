"""The shipped URDF: physically valid inertias (the source's link2/link3 are not), provenance recorded."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from controller.robots.assets import XARM6_PROBE_URDF
from controller.robots.assets.xarm6.build_urdf import repaired_inertia


def _inertias() -> dict[str, np.ndarray]:
    out = {}
    for link in ET.parse(XARM6_PROBE_URDF).getroot().findall("link"):
        e = link.find("inertial/inertia")
        if e is None:
            continue
        a = {k: float(e.attrib[k]) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
        out[link.attrib["name"]] = np.array(
            [[a["ixx"], a["ixy"], a["ixz"]], [a["ixy"], a["iyy"], a["iyz"]], [a["ixz"], a["iyz"], a["izz"]]]
        )
    return out


def test_every_inertia_satisfies_the_triangle_inequality() -> None:
    for name, inertia in _inertias().items():
        i1, i2, i3 = np.linalg.eigvalsh(inertia)
        if i3 == 0:
            continue  # the massless tip frame
        assert i1 > 0, name
        assert i1 + i2 >= i3, name


def test_repair_fixes_the_source_values_and_keeps_axes() -> None:
    link2 = np.array(
        [
            [0.0248674, -0.00430651, -0.00067797],
            [-0.00430651, 0.00485548, 0.00457245],
            [-0.00067797, 0.00457245, 0.02387827],
        ]
    )
    i1, i2, i3 = np.linalg.eigvalsh(link2)
    assert i1 + i2 < i3  # the source is invalid
    fixed = repaired_inertia(link2)
    f1, f2, f3 = np.linalg.eigvalsh(fixed)
    assert f1 + f2 >= f3
    assert (f2, f3) == (np.float64(i2), np.float64(i3)) or np.allclose([f2, f3], [i2, i3])
    _, axes = np.linalg.eigh(link2)
    _, fixed_axes = np.linalg.eigh(fixed)
    np.testing.assert_allclose(np.abs(axes.T @ fixed_axes), np.eye(3), atol=1e-9)


def test_provenance_readme_sits_beside_the_asset() -> None:
    readme = " ".join((XARM6_PROBE_URDF.parent / "README.md").read_text().split())
    assert "pybullet_data" in readme and "triangle inequality" in readme
