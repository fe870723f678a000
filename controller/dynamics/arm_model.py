"""The arm's rigid-body model from the shipped URDF, evaluated with pinocchio in one pass per control tick.

Twists and wrenches are 6-vectors ``[linear; angular]`` (pinocchio's order, the paper's ``[v; ω]``).
``LOCAL`` quantities are expressed in the probe-tip frame E; ``world`` quantities at the tip origin with world axes
(pinocchio's LOCAL_WORLD_ALIGNED).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numba
import numpy as np
import pinocchio as pin

from controller.errors import ModelError
from controller.robots.assets import XARM6_PROBE_URDF
from controller.types import FloatArray

TIP_FRAME = "probe_tip"


@dataclass
class DynamicsState:
    """Model terms at (q, q̇). Arrays are pinocchio's or reused buffers: valid until the next ``update``."""

    M_inv: FloatArray  # (n, n) [1/(kg·m²)] inverse joint-space inertia, symmetric
    h: FloatArray  # (n,) [N·m] Coriolis + centrifugal + gravity, c(q, q̇) + g(q)
    J_local: FloatArray  # (6, n) tip body twist [v; ω] in frame E
    J_world: FloatArray  # (6, n) tip twist at the tip origin, world axes
    dJdq_local: FloatArray  # (6,) J̇q̇ of the body twist (derivative of the tip twist in frame E)
    dJdq_world: FloatArray  # (6,) classical acceleration bias of the tip, world axes

    @classmethod
    def empty(cls, n: int) -> DynamicsState:
        return cls(
            M_inv=np.zeros((n, n)),
            h=np.zeros(n),
            J_local=np.zeros((6, n)),
            J_world=np.zeros((6, n)),
            dJdq_local=np.zeros(6),
            dJdq_world=np.zeros(6),
        )


@dataclass(frozen=True)
class IkSolution:
    q_rad: FloatArray
    converged: bool
    iterations: int
    position_error_m: float
    orientation_error_rad: float


@dataclass
class ArmModel:
    """Pinocchio model of the xArm 6 with the F/T sensor and probe (fixed links merged into link6)."""

    urdf_path: Path = XARM6_PROBE_URDF
    tip_frame: str = TIP_FRAME
    gravity_m_s2: float = 9.81
    base_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # robot base in the world frame
    model: pin.Model = field(init=False, repr=False)
    data: pin.Data = field(init=False, repr=False)
    tip_frame_id: int = field(init=False)
    state: DynamicsState = field(init=False, repr=False)
    _lower_flat: np.ndarray = field(init=False, repr=False)
    _upper_flat: np.ndarray = field(init=False, repr=False)
    _R_world_tip: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not Path(self.urdf_path).is_file():
            raise ModelError(f"URDF not found: {self.urdf_path}")
        self.model = pin.buildModelFromUrdf(str(self.urdf_path))
        self.model.gravity.linear = np.array([0.0, 0.0, -self.gravity_m_s2])
        self._place_base(pin.SE3(np.eye(3), np.asarray(self.base_xyz_m, dtype=float)))
        if not self.model.existFrame(self.tip_frame):
            frames = ", ".join(f.name for f in self.model.frames if f.name not in ("universe",))
            raise ModelError(
                f"URDF {self.urdf_path} has no frame {self.tip_frame!r} (the probe tip the controller regulates); "
                f"frames present: {frames}"
            )
        self.data = self.model.createData()
        self.tip_frame_id = self.model.getFrameId(self.tip_frame)
        self.state = DynamicsState.empty(self.model.nv)
        # Views of pinocchio's own storage (fixed-size members of ``data``), refreshed by every ``update``.
        self.state.M_inv = self.data.Minv
        self._R_world_tip = self.data.oMf[self.tip_frame_id].rotation
        rows, cols = np.tril_indices(self.model.nv, -1)
        self._lower_flat = rows * self.model.nv + cols
        self._upper_flat = cols * self.model.nv + rows

    def _place_base(self, T_world_base: pin.SE3) -> None:
        """Mount the base at T_world_base: everything attached to the universe moves with it."""
        self.model.jointPlacements[1] = T_world_base * self.model.jointPlacements[1]
        for frame in self.model.frames:
            if frame.parentJoint == 0 and frame.name != "universe":
                frame.placement = T_world_base * frame.placement

    @property
    def n(self) -> int:
        return int(self.model.nv)

    @property
    def q_lower_rad(self) -> FloatArray:
        return np.asarray(self.model.lowerPositionLimit)

    @property
    def q_upper_rad(self) -> FloatArray:
        return np.asarray(self.model.upperPositionLimit)

    @property
    def tau_limit_nm(self) -> FloatArray:
        return np.asarray(self.model.effortLimit)

    def update(self, q_rad: FloatArray, dq_rad_s: FloatArray) -> DynamicsState:
        """Evaluate what the control tick needs at (q, q̇): kinematics, J and J̇ in one pass, then h and M⁻¹.

        Pinocchio gives the tip terms in frame E; their world-aligned versions are rotated here (``tip_terms``)
        rather than asked for again. M itself is not needed by the QP (only M⁻¹ is); ``mass_matrix`` fills it.
        """
        model, data, fid, s = self.model, self.data, self.tip_frame_id, self.state
        pin.computeJointJacobiansTimeVariation(model, data, q_rad, dq_rad_s)  # forward kinematics, J and J̇
        s.h = pin.nonLinearEffects(model, data, q_rad, dq_rad_s)
        pin.computeMinverse(model, data, q_rad)  # fills the upper triangle of data.Minv (= s.M_inv)
        s.J_local = pin.getFrameJacobian(model, data, fid, pin.LOCAL)  # also places the tip: R_world_tip
        dJ_local = pin.getFrameJacobianTimeVariation(model, data, fid, pin.LOCAL)
        tip_terms(s.M_inv, self._R_world_tip, s.J_local, dJ_local, dq_rad_s, s.J_world, s.dJdq_local, s.dJdq_world)
        return s

    def mass_matrix(self, q_rad: FloatArray) -> FloatArray:
        """(n, n) M(q), symmetric (allocates; for set-up, tests and the hold policy, not the QP)."""
        M = np.array(pin.crba(self.model, self.data, q_rad))
        M.reshape(-1)[self._lower_flat] = M.reshape(-1)[self._upper_flat]
        return M

    # Convenience evaluations (allocate; for set-up and tests, not the control tick).

    def tip_pose(self, q_rad: FloatArray) -> FloatArray:
        """(4, 4) T_world_tip at q."""
        pin.framesForwardKinematics(self.model, self.data, q_rad)
        return np.array(self.data.oMf[self.tip_frame_id].homogeneous)

    def tip_jacobian(self, q_rad: FloatArray, *, world: bool = True) -> FloatArray:
        """(6, n) tip Jacobian at q, world-aligned (default) or in the tip frame."""
        frame = pin.LOCAL_WORLD_ALIGNED if world else pin.LOCAL
        return np.array(pin.computeFrameJacobian(self.model, self.data, q_rad, self.tip_frame_id, frame))

    def gravity_torque(self, q_rad: FloatArray) -> FloatArray:
        return np.array(pin.computeGeneralizedGravity(self.model, self.data, q_rad))

    def inverse_kinematics(
        self,
        T_world_tip: FloatArray,
        q0_rad: FloatArray,
        *,
        tolerance: float = 1e-10,
        max_iterations: int = 500,
        damping: float = 1e-6,
    ) -> IkSolution:
        """Damped least-squares IK on SE(3) (errors in the tip frame), clamped to the joint limits."""
        target = pin.SE3(T_world_tip[:3, :3], T_world_tip[:3, 3])
        q = np.array(q0_rad, dtype=float)
        err = np.zeros(6)
        iteration = 0
        while iteration < max_iterations:
            iteration += 1
            pin.framesForwardKinematics(self.model, self.data, q)
            err = pin.log6(self.data.oMf[self.tip_frame_id].actInv(target)).vector
            if float(err @ err) < tolerance**2:
                break
            J = pin.computeFrameJacobian(self.model, self.data, q, self.tip_frame_id, pin.LOCAL)
            J = pin.Jlog6(self.data.oMf[self.tip_frame_id].actInv(target)) @ J
            dq = J.T @ np.linalg.solve(J @ J.T + damping * np.eye(6), err)
            q = np.clip(pin.integrate(self.model, q, dq), self.q_lower_rad, self.q_upper_rad)
        return IkSolution(
            q_rad=q,
            converged=bool(np.linalg.norm(err) < max(tolerance, 1e-9) * 10),
            iterations=iteration,
            position_error_m=float(np.linalg.norm(err[:3])),
            orientation_error_rad=float(np.linalg.norm(err[3:])),
        )


@numba.njit(cache=True)
def tip_terms(
    M_inv: FloatArray,
    R: FloatArray,
    J_local: FloatArray,
    dJ_local: FloatArray,
    dq: FloatArray,
    J_world: FloatArray,
    dJdq_local: FloatArray,
    dJdq_world: FloatArray,
) -> None:
    """Complete one ``update`` from pinocchio's frame-E terms (R = R_world_tip), in place:

        M⁻¹ ← its upper triangle mirrored          (``computeMinverse`` fills only that)
        J_world = diag(R, R) J_E                    (pinocchio's LOCAL_WORLD_ALIGNED Jacobian)
        J̇q̇_E = J̇_E q̇
        J̇q̇_world = [R (a + ω × v); R α]         with [v; ω] = J_E q̇, [a; α] = J̇q̇_E: the classical acceleration
                                                    bias of the tip (LOCAL_WORLD_ALIGNED J̇ times q̇ in pinocchio 4)

    As pinocchio calls these are three allocations and ~2 µs of binding overhead per tick; the module's tests
    hold them to pinocchio's own world-aligned evaluations at 1e-12.
    """
    n = M_inv.shape[0]
    for i in range(n):
        for j in range(i):
            M_inv[i, j] = M_inv[j, i]
    v0 = v1 = v2 = w0 = w1 = w2 = 0.0  # the tip twist J_E q̇
    for j in range(n):
        v0 += J_local[0, j] * dq[j]
        v1 += J_local[1, j] * dq[j]
        v2 += J_local[2, j] * dq[j]
        w0 += J_local[3, j] * dq[j]
        w1 += J_local[4, j] * dq[j]
        w2 += J_local[5, j] * dq[j]
    for r in range(6):
        a = 0.0
        for j in range(n):
            a += dJ_local[r, j] * dq[j]
        dJdq_local[r] = a
    c0 = dJdq_local[0] + w1 * v2 - w2 * v1  # a + ω × v, frame E
    c1 = dJdq_local[1] + w2 * v0 - w0 * v2
    c2 = dJdq_local[2] + w0 * v1 - w1 * v0
    for i in range(3):
        for j in range(n):
            J_world[i, j] = R[i, 0] * J_local[0, j] + R[i, 1] * J_local[1, j] + R[i, 2] * J_local[2, j]
            J_world[3 + i, j] = R[i, 0] * J_local[3, j] + R[i, 1] * J_local[4, j] + R[i, 2] * J_local[5, j]
        dJdq_world[i] = R[i, 0] * c0 + R[i, 1] * c1 + R[i, 2] * c2
        dJdq_world[3 + i] = R[i, 0] * dJdq_local[3] + R[i, 1] * dJdq_local[4] + R[i, 2] * dJdq_local[5]
