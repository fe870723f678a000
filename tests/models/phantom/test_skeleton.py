"""Ribs, sacrum and iliac crests: where they are, that they follow the spine, and that the beam still gets through."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import pytest

from models.phantom import build_phantom, parse_spec
from models.phantom.anatomy import THORACIC, rib_dimensions
from models.phantom.phantom import Phantom, _posterior_point_mm
from models.phantom.ribs import build_ribs
from models.phantom.shapes import Ellipsoid
from tests.models.phantom.conftest import BASE_SPEC


def _spec(**changes: Any) -> dict[str, Any]:
    """The base spec with ribs and pelvis on (they are off by default for now)."""
    spec = copy.deepcopy(BASE_SPEC)
    spec.update({"ribs": {}, "pelvis": True, **changes})
    return spec


@pytest.fixture(scope="module")
def phantom() -> Phantom:
    return build_phantom(parse_spec(_spec()))


def test_ribs_and_pelvis_are_off_by_default() -> None:
    p = build_phantom(parse_spec(BASE_SPEC))
    assert p.ribs == () and p.pelvis == ()
    assert len(p.bones) == sum(len(v.parts) for v in p.vertebrae)


def _first_bone_depth_mm(phantom: Phantom, x_mm: float, y_mm: float) -> tuple[float, Ellipsoid | None]:
    """Depth below the skin of the first bone a ray straight down (−z) at (x, y) meets (inf: none)."""
    skin = float(phantom.skin.height_mm(x_mm, y_mm))
    origin, down = np.array([x_mm, y_mm, skin]), np.array([0.0, 0.0, -1.0])
    best, hit = np.inf, None
    for e in phantom.bones:
        u, v = e.A_per_mm @ (origin - e.centre_mm), e.A_per_mm @ down
        a, b, c = v @ v, 2.0 * u @ v, u @ u - 1.0
        disc = b * b - 4.0 * a * c
        if disc < 0:
            continue
        t = (-b - np.sqrt(disc)) / (2.0 * a)
        if 0 < t < best:
            best, hit = float(t), e
    return best, hit


def test_twelve_rib_pairs_on_the_thoracic_levels(phantom: Phantom) -> None:
    pairs = {(r.level, r.side) for r in phantom.ribs}
    assert pairs == {(lv, side) for lv in THORACIC for side in ("left", "right")}
    assert all(p.part == "rib" and p.level == r.level for r in phantom.ribs for p in r.parts)
    assert len(phantom.truth.to_json()["ribs"]) == 24


def test_ribs_attach_at_the_costovertebral_and_costotransverse_joints(phantom: Phantom) -> None:
    for rib in phantom.ribs:
        v = phantom.vertebra(rib.level)
        sign = 1.0 if rib.side == "right" else -1.0
        tp = [
            p
            for p in v.parts
            if p.part == "transverse" and np.sign((v.pose.R.T @ (p.centre_mm - v.pose.centre_mm))[0]) == sign
        ]
        tp_tip = tp[0].centre_mm + tp[0].axes[:, 2] * tp[0].semi_mm[2] * np.sign(
            (v.pose.R.T @ tp[0].axes[:, 2])[0] * sign
        )
        assert np.linalg.norm(rib.tubercle_mm - tp_tip) < 12.0, rib  # on the transverse process's tip
        head_local = v.pose.R.T @ (rib.head_mm - v.body.centre_mm)
        u = head_local / (v.body.semi_mm)
        assert 0.8 < np.linalg.norm(u) < 1.2, rib  # on the body's surface
        assert head_local[2] > 0 and head_local[0] * sign > 0  # its postero-lateral corner, this rib's side
        # The rib goes out laterally, then anteriorly.
        ends = np.array([p.centre_mm for p in rib.parts])
        lateral = (v.pose.R.T @ (ends - v.pose.centre_mm).T).T[:, 0] * sign
        assert lateral[-1] > lateral[1] + 20.0


def test_ribs_follow_their_vertebra_and_the_convex_side_swings_back() -> None:
    still = build_phantom(
        parse_spec(_spec(curves=[{"upper": "T5", "lower": "T12", "cobb_deg": 30.0, "apex_rotation_deg": 0.0}]))
    )
    turned = build_phantom(
        parse_spec(_spec(curves=[{"upper": "T5", "lower": "T12", "cobb_deg": 30.0, "apex_rotation_deg": 20.0}]))
    )
    for a, b in zip(still.ribs, turned.ribs, strict=True):
        va, vb = still.vertebra(a.level).pose, turned.vertebra(b.level).pose
        local_a = va.R.T @ (a.angle_mm - va.centre_mm)
        local_b = vb.R.T @ (b.angle_mm - vb.centre_mm)
        assert np.allclose(local_a, local_b, atol=1e-6)  # rigid with the vertebra
    apex = {r.side: r for r in turned.ribs if r.level == "T8"}
    flat = {r.side: r for r in still.ribs if r.level == "T8"}
    hump = (apex["right"].angle_mm[2] - apex["left"].angle_mm[2]) - (
        flat["right"].angle_mm[2] - flat["left"].angle_mm[2]
    )
    assert hump > 8.0  # right-convex curve: the right ribs' angles come back (the rib hump)


def test_ribs_can_be_narrowed_or_removed() -> None:
    assert build_phantom(parse_spec(_spec(ribs=None))).ribs == ()
    some = build_phantom(parse_spec(_spec(ribs={"from": "T3", "to": "T6"})))
    assert sorted({r.level for r in some.ribs}) == ["T3", "T4", "T5", "T6"]
    lumbar_only = build_phantom(parse_spec(_spec(levels={"from": "L1", "to": "L5"}, curves=[])))
    assert lumbar_only.ribs == ()


def test_sacrum_and_iliac_crests_hang_below_l5(phantom: Phantom) -> None:
    l5, l4 = phantom.vertebra("L5"), phantom.vertebra("L4")
    sacrum = [e for e in phantom.pelvis if e.part == "sacrum"]
    crests = [e for e in phantom.pelvis if e.part == "iliac_crest"]
    assert [e.level for e in sacrum] == ["S1", "S2", "S3", "S4", "S5"]
    ys = [e.centre_mm[1] for e in sacrum]
    assert ys[0] < l5.body.centre_mm[1] - l5.body.semi_mm[1] and all(np.diff(ys) < 0)
    top = max(float(e.centre_mm[1] + e.semi_mm[1]) for e in crests)
    assert l5.body.centre_mm[1] < top < l4.body.centre_mm[1]  # Tuffier's line: the L4–L5 level
    assert max(abs(e.centre_mm[0]) for e in crests) > 110.0
    assert build_phantom(parse_spec(_spec(pelvis=False))).pelvis == ()
    assert build_phantom(parse_spec(_spec(levels={"from": "T1", "to": "L3"}))).pelvis == ()


@pytest.mark.parametrize(
    "changes",
    [
        {},
        {"tissue_depth_mm": 5.0, "bmi": 12.0},
        {"lordosis_deg": 90.0},
        {"kyphosis_deg": 90.0, "tissue_depth_mm": 40.0},
    ],
)
def test_ribs_and_pelvis_stay_under_the_skin(changes: dict[str, Any]) -> None:
    spec = parse_spec(_spec(**changes))
    p = build_phantom(spec)
    margin = max(2.0, 0.5 * spec.tissue_depth_mm)
    for e in (*[q for r in p.ribs for q in r.parts], *p.pelvis):
        top = _posterior_point_mm(e)
        assert float(p.skin.height_mm(top[0], top[1])) - top[2] >= margin - 1e-6, (e.level, e.part)


def test_default_phantom_ribs_are_not_moved_to_fit_the_skin(phantom: Phantom) -> None:
    # The fitting step only acts on thin or steep backs: on the default one every rib is rigid with its vertebra.
    for rib in phantom.ribs:
        v = phantom.vertebra(rib.level)
        local = build_ribs(rib.level, v.dims, rib_dimensions(rib.level))[1 if rib.side == "right" else 0]
        for placed, built in zip(rib.parts, local.parts, strict=True):
            assert np.allclose(placed.centre_mm, v.pose.R @ built.centre_mm + v.pose.centre_mm, atol=1e-9)


def test_the_beam_passes_between_lumbar_laminae(phantom: Phantom) -> None:
    """Between two lumbar spinous processes the beam reaches past the laminae (to the body or the disc)."""
    for upper, lower in (("L2", "L3"), ("L3", "L4"), ("L4", "L5")):
        up, lo = phantom.vertebra(upper), phantom.vertebra(lower)
        lamina_depth = min(
            _first_bone_depth_mm(phantom, float(up.sp_tip_mm[0]) + 8.0, float(up.sp_tip_mm[1]))[0],
            _first_bone_depth_mm(phantom, float(lo.sp_tip_mm[0]) + 8.0, float(lo.sp_tip_mm[1]))[0],
        )
        deepest = 0.0
        for y in np.linspace(lo.sp_tip_mm[1], up.sp_tip_mm[1], 25):
            x = float(np.interp(y, [lo.sp_tip_mm[1], up.sp_tip_mm[1]], [lo.sp_tip_mm[0], up.sp_tip_mm[0]]))
            deepest = max(deepest, min(_first_bone_depth_mm(phantom, x + dx, y)[0] for dx in (0.0, 8.0)))
        assert deepest > lamina_depth + 15.0, (upper, lower)


def test_the_beam_passes_between_ribs(phantom: Phantom) -> None:
    """Lateral to the rib angles, a beam between two ribs misses them (the intercostal spaces are open)."""
    for level in ("T4", "T7", "T10"):
        v = phantom.vertebra(level)
        x = float(v.body.centre_mm[0]) + 70.0
        hits = [
            _first_bone_depth_mm(phantom, x, float(y))
            for y in np.arange(v.body.centre_mm[1] - 40.0, v.body.centre_mm[1] + 10.0, 1.0)
        ]
        on_rib = [h for h in hits if h[1] is not None and h[1].part == "rib"]
        past = [h for h in hits if h[1] is None or h[1].part != "rib"]
        assert on_rib and past, level


def test_ribs_shadow_thoracic_frames_and_leave_lumbar_ones_alone(phantom: Phantom) -> None:
    """Rendered through the simulator's public API: with ribs the deep half of thoracic frames is darker (the ribs'
    shadows); lumbar frames are the same image with or without them."""
    from models.ultrasound import UltrasoundSimulator, probe_pose_on_skin

    without = build_phantom(parse_spec(_spec(ribs=None)))
    with_ribs, no_ribs = UltrasoundSimulator(phantom), UltrasoundSimulator(without)
    darker = []
    for level in ("T4", "T6", "T8", "T10"):
        tip = phantom.vertebra(level).sp_tip_mm
        for dy in (-8.0, 0.0, 8.0):
            T = probe_pose_on_skin(phantom, tip[0], tip[1] + dy)
            a = with_ribs.render(T, 10.0).image[300:].astype(float)
            b = no_ribs.render(T, 10.0).image[300:].astype(float)
            darker.append(b.mean() - a.mean())
    assert np.mean(darker) > 2.0 and sum(d > 2.0 for d in darker) >= 3, np.round(darker, 2)
    tip = phantom.vertebra("L3").sp_tip_mm
    T = probe_pose_on_skin(phantom, tip[0], tip[1] + 5.0)
    assert np.array_equal(with_ribs.render(T, 10.0).image, no_ribs.render(T, 10.0).image)
