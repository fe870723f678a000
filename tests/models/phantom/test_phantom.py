import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from models.errors import PhantomFilesError
from models.phantom import build_phantom, load_phantom, parse_spec
from models.phantom.truth import coronal_tilt_deg

CURVE_SETS = [
    [{"upper": "T5", "lower": "T12", "cobb_deg": 30.0}],
    [{"upper": "T4", "lower": "T11", "cobb_deg": -47.5, "apex_rotation_deg": 15.0}],
    [{"upper": "T8", "lower": "L3", "cobb_deg": 22.0}],
    [{"upper": "T5", "lower": "T11", "cobb_deg": 40.0}, {"upper": "T11", "lower": "L4", "cobb_deg": -32.0}],
    [{"upper": "T1", "lower": "T6", "cobb_deg": 12.0}, {"upper": "T9", "lower": "L5", "cobb_deg": -85.0}],
]


def _endplate_tilt_from_solid(phantom: Any, level: str) -> float:
    """Endplate normal recovered from the body ellipsoid's quadric (its A matrix), not from the pose."""
    body = next(p for p in phantom.vertebra(level).parts if p.part == "body")
    Q = body.A_per_mm.T @ body.A_per_mm  # axes diag(1/semi^2) axes^T
    values, vectors = np.linalg.eigh(Q)
    semi = 1.0 / np.sqrt(values)
    height_axis = vectors[:, int(np.argmin(np.abs(semi - phantom.vertebra(level).dims.body_height_mm / 2.0)))]
    return coronal_tilt_deg(height_axis)


@pytest.mark.parametrize("curves", CURVE_SETS)
@pytest.mark.parametrize(("kyphosis", "lordosis"), [(30.0, 35.0), (55.0, 10.0)])
def test_cobb_angle_measured_on_the_solids_equals_the_spec(
    spec_dict: dict[str, Any], curves: list[dict[str, Any]], kyphosis: float, lordosis: float
) -> None:
    spec_dict.update(curves=curves, kyphosis_deg=kyphosis, lordosis_deg=lordosis)
    phantom = build_phantom(parse_spec(spec_dict))
    for curve, truth in zip(curves, phantom.truth.curves, strict=True):
        measured = _endplate_tilt_from_solid(phantom, curve["upper"]) - _endplate_tilt_from_solid(
            phantom, curve["lower"]
        )
        assert measured == pytest.approx(curve["cobb_deg"], abs=0.5)
        assert truth.cobb_deg == pytest.approx(curve["cobb_deg"], abs=0.5)


def test_right_convex_curve_bends_right_and_spinous_processes_deviate_less(spec_dict: dict[str, Any]) -> None:
    phantom = build_phantom(parse_spec(spec_dict))
    apex = phantom.vertebra("T9")
    ends = [phantom.vertebra("T5"), phantom.vertebra("T12")]
    chord_x = np.mean([v.body.centre_mm[0] for v in ends])
    assert apex.body.centre_mm[0] - chord_x > 5.0  # convex to the patient's right (+x)
    sp_chord_x = np.mean([v.sp_tip_mm[0] for v in ends])
    assert 0.0 < apex.sp_tip_mm[0] - sp_chord_x < apex.body.centre_mm[0] - chord_x
    assert apex.pose.axial_rotation_deg < 0.0  # spinous process turned to the concave (left) side
    spa = phantom.truth.curves[0].spa_deg
    assert 0.0 < spa < 30.0


def test_frame_p_origin_is_the_l5_spinous_tip_and_axes_point_right_cranial_posterior(spec_dict: dict[str, Any]) -> None:
    phantom = build_phantom(parse_spec(spec_dict))
    np.testing.assert_allclose(phantom.vertebra("L5").sp_tip_mm, 0.0, atol=1e-9)
    t1, l5 = phantom.vertebra("T1"), phantom.vertebra("L5")
    assert t1.sp_tip_mm[1] > 300.0  # cranial is +y
    for v in (t1, l5):
        assert v.sp_tip_mm[2] > v.body.centre_mm[2] + 40.0  # spinous processes are posterior (+z)
    assert float(phantom.skin.height_mm(0.0, 0.0)) == pytest.approx(spec_dict["tissue_depth_mm"], abs=1e-6)


def test_build_is_deterministic_and_truth_json_has_the_schema(spec_dict: dict[str, Any]) -> None:
    a = build_phantom(parse_spec(spec_dict)).truth.to_json()
    b = build_phantom(parse_spec(spec_dict)).truth.to_json()
    assert a == b
    assert a["schema"] == "sonospine.truth/1"
    level = a["levels"][0]
    assert set(level) >= {
        "name",
        "sp_tip_mm",
        "upper_endplate_tilt_deg",
        "lower_endplate_tilt_deg",
        "axial_rotation_deg",
    }
    assert set(a["curves"][0]) == {"upper", "lower", "cobb_deg", "spa_deg"}
    assert [lv["name"] for lv in a["levels"]][:2] == ["T1", "T2"]


def test_save_writes_a_metre_mesh_and_load_round_trips(spec_dict: dict[str, Any], tmp_path: Path) -> None:
    phantom = build_phantom(parse_spec(spec_dict))
    phantom.save(tmp_path)
    lines = (tmp_path / "skin.obj").read_text().splitlines()
    vertices = np.array([[float(v) for v in line.split()[1:]] for line in lines if line.startswith("v ")])
    faces = [line for line in lines if line.startswith("f ")]
    assert len(faces) <= 20_000
    assert np.abs(vertices).max() < 1.0  # metres, not millimetres
    np.testing.assert_allclose(vertices[:, 2], phantom.skin_height_m(vertices[:, 0], vertices[:, 1]), atol=2e-6)
    loaded = load_phantom(tmp_path)
    assert loaded.truth.to_json() == phantom.truth.to_json()

    truth = json.loads((tmp_path / "truth.json").read_text())
    truth["levels"][3]["sp_tip_mm"][0] += 5.0
    (tmp_path / "truth.json").write_text(json.dumps(truth))
    with pytest.raises(PhantomFilesError, match="does not match"):
        load_phantom(tmp_path)


def test_skin_normal_is_unit_outward_and_matches_the_height_gradient(spec_dict: dict[str, Any]) -> None:
    phantom = build_phantom(parse_spec(spec_dict))
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.06, 0.06, 50)
    y = rng.uniform(0.0, 0.35, 50)
    n = phantom.skin_normal(x, y)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    assert np.all(n[:, 2] > 0.5)
    h = 1e-5
    dzdx = (phantom.skin_height_m(x + h, y) - phantom.skin_height_m(x - h, y)) / (2 * h)
    dzdy = (phantom.skin_height_m(x, y + h) - phantom.skin_height_m(x, y - h)) / (2 * h)
    expected = np.stack([-dzdx, -dzdy, np.ones_like(x)], axis=1)
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(n, expected, atol=1e-6)


def test_contact_stiffness_is_kilonewtons_per_metre_and_softer_over_thicker_tissue(spec_dict: dict[str, Any]) -> None:
    stiff = build_phantom(parse_spec({**spec_dict, "tissue_depth_mm": 12.0, "bmi": 19.0}))
    soft = build_phantom(parse_spec({**spec_dict, "tissue_depth_mm": 40.0, "bmi": 33.0}))
    for p in (stiff, soft):
        assert 1_000.0 < p.contact_stiffness_n_m < 50_000.0
        assert p.contact_damping_n_s_m == pytest.approx(0.03 * p.contact_stiffness_n_m)
    assert stiff.contact_stiffness_n_m > 2.0 * soft.contact_stiffness_n_m
    ridge_per_area = stiff.contact.ridge_stiffness_n_m / 20.0
    sides_per_area = stiff.contact.paraspinal_stiffness_n_m / 60.0
    assert ridge_per_area > sides_per_area  # the bony ridge is stiffer


def test_skin_mesh_loads_into_pybullet_and_rays_hit_the_height_field(spec_dict: dict[str, Any], tmp_path: Path) -> None:
    import pybullet as pb

    phantom = build_phantom(parse_spec(spec_dict))
    phantom.save(tmp_path)
    client = pb.connect(pb.DIRECT)
    try:
        shape = pb.createCollisionShape(
            pb.GEOM_MESH,
            fileName=str(tmp_path / "skin.obj"),
            flags=pb.GEOM_FORCE_CONCAVE_TRIMESH,
            physicsClientId=client,
        )
        pb.createMultiBody(0.0, shape, physicsClientId=client)
        xs, ys = np.array([0.0, 0.03, -0.05]), np.array([0.05, 0.2, 0.33])
        hits = pb.rayTestBatch(
            [(x, y, 1.0) for x, y in zip(xs, ys, strict=True)],
            [(x, y, -1.0) for x, y in zip(xs, ys, strict=True)],
            physicsClientId=client,
        )
    finally:
        pb.disconnect(client)
    z_hit = np.array([h[3][2] for h in hits])
    np.testing.assert_allclose(z_hit, phantom.skin_height_m(xs, ys), atol=3e-4)  # 4 × 5 mm facets
