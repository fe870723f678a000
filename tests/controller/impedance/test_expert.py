"""The simulated expert: reproducible, on the skin, tight over soft tissue and dispersed over bone."""

from __future__ import annotations

import numpy as np

from controller.impedance.back import ParametricBack
from controller.impedance.expert import SimulatedExpert


def test_same_seed_same_demonstrations_other_seed_different() -> None:
    a = SimulatedExpert(seed=3).demonstrations(3)
    b = SimulatedExpert(seed=3).demonstrations(3)
    c = SimulatedExpert(seed=4).demonstrations(3)
    assert [d.digest() for d in a] == [d.digest() for d in b]
    assert a[0].digest() != c[0].digest()


def test_skin_normal_matches_finite_differences() -> None:
    back = ParametricBack()
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-0.05, 0.05, 20), rng.uniform(0.0, 0.4, 20)
    h = 1e-6
    dz_dx = (back.skin_height_m(x + h, y) - back.skin_height_m(x - h, y)) / (2 * h)
    dz_dy = (back.skin_height_m(x, y + h) - back.skin_height_m(x, y - h)) / (2 * h)
    expected = np.column_stack([-dz_dx, -dz_dy, np.ones_like(x)])
    expected /= np.linalg.norm(expected, axis=1, keepdims=True)
    np.testing.assert_allclose(back.skin_normal(x, y), expected, atol=1e-8)


def test_probe_presses_into_the_skin_along_its_axis() -> None:
    expert = SimulatedExpert(seed=1)
    demo = expert.demonstration(0)
    T_pw = np.linalg.inv(expert.T_world_P)
    p_patient = demo.p_world_probe_m @ T_pw[:3, :3].T + T_pw[:3, 3]
    skin = expert.back.skin_height_m(p_patient[:, 0], p_patient[:, 1])
    depth_m = skin - p_patient[:, 2]
    assert np.all(depth_m > 0.0005) and np.all(depth_m < 0.02)
    probe_axis_world = demo.R_world_probe[:, :, 2]
    assert np.all(probe_axis_world[:, 2] < -0.9)  # pointing down into a prone patient's back
    force_along_axis = -np.einsum("ni,ni->n", probe_axis_world, demo.wrench_world[:, :3])
    assert np.all(force_along_axis > 5.0)


def test_velocity_is_the_derivative_of_position() -> None:
    demo = SimulatedExpert(seed=2).demonstration(1)
    fd = np.gradient(demo.p_world_probe_m, demo.time_s, axis=0)
    np.testing.assert_allclose(demo.v_world_probe_m_s[2:-2], fd[2:-2], atol=2e-3)


def test_spread_is_tight_over_soft_tissue_and_wide_over_bone() -> None:
    back = ParametricBack()
    expert = SimulatedExpert(back=back, seed=7)
    y = np.linspace(0.03, 0.37, 60)
    lateral = []
    for m in range(40):
        v = expert._draw(m)
        lateral.append(expert._spread(expert.config.lateral_sigma_m, y) * expert._unit_series(v.lateral, y))
    spread = np.std(np.array(lateral), axis=0)
    soft, bony = y < back.soft_end_y_m, y > back.bony_start_y_m
    assert spread[soft].max() < 0.0015 < 0.004 < spread[bony].min()


def test_durations_differ_between_demonstrations() -> None:
    durations = [d.duration_s for d in SimulatedExpert(seed=9).demonstrations(5)]
    assert np.ptp(durations) > 0.3
