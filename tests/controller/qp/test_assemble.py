"""The compiled QP assembly equals the readable numpy specification."""

from __future__ import annotations

import numpy as np
import pytest

from controller.dynamics import ArmModel
from controller.qp import ContactModel
from controller.qp.assemble import AssemblyBuffers, assemble_compiled, assemble_numpy, friction_per_newton
from tests.controller.conftest import random_configuration


@pytest.mark.parametrize("measured", [False, True], ids=["commanded-force", "measured-force"])
@pytest.mark.parametrize(
    "contact", [ContactModel.free(), ContactModel.normal(0.3), ContactModel.face(0.2)], ids=lambda c: c.name
)
def test_kernel_matches_the_numpy_reference(
    arm_model: ArmModel, rng: np.random.Generator, contact: ContactModel, measured: bool
) -> None:
    n, n_c, m = 6, contact.n_c, 11
    for _ in range(5):
        q = random_configuration(arm_model, rng)
        dyn = arm_model.update(q, rng.uniform(-1, 1, n))
        args = (
            dyn.M_inv,
            dyn.h,
            dyn.J_local,
            dyn.dJdq_local,
            np.ascontiguousarray(contact.B_c),
            rng.normal(size=3),
            rng.normal(size=(m, n)),
            rng.normal(size=m),
            rng.normal(size=m),
            rng.uniform(0.1, 2, m),
            rng.normal(size=n_c),
            rng.uniform(0.1, 2, n_c),
            float(rng.normal(5.0, 2.0)),
            float(rng.normal(0.0, 0.02)),
            measured,
            1e-9,
        )
        outs = []
        for assemble in (assemble_numpy, assemble_compiled):
            nu = n + n_c
            out = AssemblyBuffers.allocate(
                n, n_c, m, np.zeros((nu, nu)), np.zeros(nu), np.zeros((n_c, nu)), np.zeros(n_c)
            )
            assemble(*args, out)
            outs.append(out)
        for name in ("X_T", "Gamma", "H", "g", "E", "e"):
            np.testing.assert_allclose(
                getattr(outs[1], name), getattr(outs[0], name), rtol=1e-12, atol=1e-12, err_msg=name
            )


def test_friction_opposes_the_sliding_direction_in_the_face_plane() -> None:
    R = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # the board's R_d: x_E = -z_world
    out = np.zeros(3)
    friction_per_newton(R, np.array([0.0, 0.0, 1.0]), 0.5, out)
    np.testing.assert_allclose(out, [0.5, 0.0, 0.0])  # sliding along -x_E: friction along +x_E
    friction_per_newton(R, np.array([1.0, 0.0, 0.0]), 0.5, out)  # along the normal only: no in-plane direction
    np.testing.assert_allclose(out, 0.0)
