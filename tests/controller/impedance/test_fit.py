"""Learning from simulated demonstrations: stiffer where demonstrations agree, softer where they disperse."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from controller.impedance.back import ParametricBack, default_phantom_back
from controller.impedance.errors import DemonstrationError, GainsSchemaError
from controller.impedance.expert import SimulatedExpert
from controller.impedance.fit import FitConfig, GainsModel, fit_gains, orientation_coordinates
from controller.impedance.gains import APPARENT_INERTIA_KG_M2, APPARENT_MASS_KG, closed_loop_damping_ratio
from controller.impedance.gains_file import GAINS_SCHEMA, load_gains, load_schedule, write_gains
from controller.impedance.gmm import GmmConfig
from controller.impedance.so3 import exp_map

BACK = ParametricBack()


def _fit(seed: int, **config: object) -> tuple[SimulatedExpert, GainsModel]:
    expert = SimulatedExpert(back=BACK, seed=seed)
    return expert, fit_gains(expert.demonstrations(5), FitConfig(**config))  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def fitted() -> tuple[SimulatedExpert, GainsModel]:
    return _fit(seed=1)


def _regions(expert: SimulatedExpert, model: GainsModel) -> tuple[np.ndarray, np.ndarray]:
    """Masks over the schedule: where the mean path lies over thick soft tissue, and over bone."""
    T_pw = np.linalg.inv(expert.T_world_P)
    y_patient = (model.quantities["position"].gmr.mean @ T_pw[:3, :3].T + T_pw[:3, 3])[:, 1]
    weight = BACK.bony_weight(y_patient)
    return weight == 0.0, weight == 1.0


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_stiffer_where_demonstrations_concentrate(seed: int) -> None:
    # The expert disperses laterally and in tilt over bone (P y > 0.22 m) and is tight over the thick lumbar
    # tissue (P y < 0.12 m). The lateral stiffness and the softest rotational axis must follow.
    expert, model = _fit(seed)
    soft, bony = _regions(expert, model)
    assert soft.sum() > 20 and bony.sum() > 20
    table = model.schedule.table
    lateral = expert.T_world_P[:3, 0]  # the patient's right, in world axes
    K_lateral = np.einsum("i,tij,j->t", lateral, table[:, 0], lateral)
    assert np.median(K_lateral[soft]) > 2.0 * np.median(K_lateral[bony])
    assert K_lateral[soft].min() > K_lateral[bony].max()
    K_R_softest = np.linalg.eigvalsh(table[:, 2])[:, 0]
    assert np.median(K_R_softest[soft]) > 1.5 * np.median(K_R_softest[bony])
    # The measured spread agrees: the lateral GMR standard deviation is larger over bone.
    lateral_sd = np.sqrt(np.einsum("i,tij,j->t", lateral, model.quantities["position"].gmr.covariance, lateral))
    assert np.median(lateral_sd[bony]) > 2.0 * np.median(lateral_sd[soft])


def test_gains_are_in_range_and_well_damped(fitted: tuple[SimulatedExpert, GainsModel]) -> None:
    _, model = fitted
    table = model.schedule.table
    for g, (low, high) in ((0, (200.0, 2000.0)), (2, (2.0, 20.0))):
        eig = np.linalg.eigvalsh(table[:, g])
        assert eig.min() >= low - 1e-9 and eig.max() <= high + 1e-9
    raw_max = np.linalg.eigvalsh(model.quantities["position"].raw_inverse).max()
    assert raw_max > 1e5  # the paper's proxy would have asked for far more than the arm allows
    assert closed_loop_damping_ratio(table[:, 0], table[:, 1], APPARENT_MASS_KG).min() >= 0.7
    assert closed_loop_damping_ratio(table[:, 2], table[:, 3], APPARENT_INERTIA_KG_M2).min() >= 0.7


def test_em_converged_with_the_paper_settings(fitted: tuple[SimulatedExpert, GainsModel]) -> None:
    _, model = fitted
    for q in model.quantities.values():
        assert q.fit.converged and q.gmm.n_components == 4
        assert np.diff(q.fit.objective_history)[-1] < 1e-4


def test_dtw_alignment_tightens_the_demonstrations(fitted: tuple[SimulatedExpert, GainsModel]) -> None:
    expert, aligned_model = fitted
    plain = fit_gains(expert.demonstrations(5), FitConfig(use_dtw=False))
    # Sweep-direction (world y) spread across demonstrations at the same instant: timing differences inflate it.
    spread_dtw = aligned_model.aligned.position_m[:, :, 1].std(axis=0).mean()
    spread_plain = plain.aligned.position_m[:, :, 1].std(axis=0).mean()
    assert spread_dtw < 0.5 * spread_plain


def test_progress_axis_runs_along_the_sweep(fitted: tuple[SimulatedExpert, GainsModel]) -> None:
    _, model = fitted
    progress = model.schedule.progress
    assert progress is not None and progress[0] == 0.0 and progress[-1] == pytest.approx(1.0)
    assert np.all(np.diff(progress) >= 0.0)
    i = 120
    np.testing.assert_allclose(model.schedule.at_progress(float(progress[i])).K_u_P, model.schedule.table[i, 0])


def test_orientation_about_identity_crosses_no_branch_cut() -> None:
    # A probe pointing down is a half-turn from the identity: the paper's ωθ sit at θ ≈ π.
    rng = np.random.default_rng(0)
    R_down = exp_map(np.array([0.0, np.pi, 0.0]))
    R = np.stack([exp_map(0.05 * rng.standard_normal((50, 3))) @ R_down for _ in range(5)])
    coords, _ = orientation_coordinates(R, "identity")
    assert np.max(np.linalg.norm(np.diff(coords, axis=1), axis=2)) < 0.5  # no ±π flips within a demonstration
    assert np.ptp(coords[:, 0, :], axis=0).max() < 0.5  # and every demonstration starts on the same branch
    np.testing.assert_allclose(exp_map(coords), R, atol=1e-12)


def test_gains_file_round_trip(tmp_path: Path, fitted: tuple[SimulatedExpert, GainsModel]) -> None:
    _, model = fitted
    path = tmp_path / "gains.json"
    write_gains(model, path)
    doc = json.loads(path.read_text())
    assert doc["schema"] == GAINS_SCHEMA
    assert set(doc["schedule"]) == {"time_s", "progress", "K_u_P", "K_u_D", "K_R_P", "K_R_D"}
    assert {"components", "raw_inverse_covariances", "ranges", "demonstrations", "fit"} <= set(doc)
    assert len(doc["components"]["orientation"]["priors"]) == 4
    loaded = load_gains(path)
    np.testing.assert_array_equal(loaded.schedule.table, model.schedule.table)
    for t in (0.0, 2.71, 9.0):
        np.testing.assert_array_equal(load_schedule(path).at(t).K_R_D, model.schedule.at(t).K_R_D)
    np.testing.assert_array_equal(loaded.components["velocity"].means, model.quantities["velocity"].gmm.means)


def test_gains_file_of_another_version_or_unsafe_is_refused(
    tmp_path: Path, fitted: tuple[SimulatedExpert, GainsModel]
) -> None:
    _, model = fitted
    path = tmp_path / "gains.json"
    doc = write_gains(model, path)
    doc["schema"] = "sonospine.gains/2"
    path.write_text(json.dumps(doc))
    with pytest.raises(GainsSchemaError, match=r"'sonospine.gains/2'; this version reads 'sonospine.gains/1'"):
        load_gains(path)
    doc["schema"] = GAINS_SCHEMA
    doc["schedule"]["K_u_P"][10] = (5000.0 * np.eye(3)).tolist()
    path.write_text(json.dumps(doc))
    with pytest.raises(GainsSchemaError, match="K_u_P eigenvalues"):
        load_gains(path)
    doc["ranges"]["K_u_P_n_per_m"] = [200.0, 9000.0]
    path.write_text(json.dumps(doc))
    with pytest.raises(GainsSchemaError, match="xArm admittance limits"):
        load_gains(path)


def test_too_few_demonstrations_for_the_fit() -> None:
    demos = SimulatedExpert(back=BACK, seed=0).demonstrations(3)
    with pytest.raises(DemonstrationError, match="at least 4"):
        fit_gains(demos)
    with pytest.raises(DemonstrationError, match="too few for K=60"):
        fit_gains(SimulatedExpert(back=BACK, seed=0).demonstrations(4), FitConfig(gmm=GmmConfig(n_components=60)))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_on_the_phantom_back_stiffness_follows_the_spread(seed: int) -> None:
    # models.phantom's scoliotic back (25° right thoracic): its curves are larger than the parametric back's,
    # so K = 4 components leave more of the mean's curvature in the orientation covariance; K = 6 is needed
    # for the rotational ordering there (see docs/impedance/NOTES.md).
    back = default_phantom_back()
    expert = SimulatedExpert(back=back, seed=seed)
    demos = expert.demonstrations(5)
    lateral = expert.T_world_P[:3, 0]
    for K in (4, 6):
        model = fit_gains(demos, FitConfig(gmm=GmmConfig(n_components=K)))
        T_pw = np.linalg.inv(expert.T_world_P)
        y_patient = (model.quantities["position"].gmr.mean @ T_pw[:3, :3].T + T_pw[:3, 3])[:, 1]
        soft, bony = back.bony_weight(y_patient) == 0.0, back.bony_weight(y_patient) == 1.0
        K_lateral = np.einsum("i,tij,j->t", lateral, model.schedule.table[:, 0], lateral)
        assert np.median(K_lateral[soft]) > 2.0 * np.median(K_lateral[bony]), K
        if K == 6:
            K_R_softest = np.linalg.eigvalsh(model.schedule.table[:, 2])[:, 0]
            assert np.median(K_R_softest[soft]) > 1.3 * np.median(K_R_softest[bony])
