"""Force faults: a push on the probe, the robot's own force reference running away, a rigid obstacle under it."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, ClassVar, Literal

import numpy as np

from controller.faults.base import Fault, FaultCategory, FaultInjectionError
from controller.robots.base import Observation
from controller.safety import Rule
from controller.scan.procedure import ScanPhase
from controller.types import FloatArray

if TYPE_CHECKING:
    from controller.faults.rig import FaultRig
    from controller.scan.job import ScanJob


PushDirection = Literal["out", "in", "lateral"]
_PUSH_WORDS = {
    "out": "along the probe axis, out of the patient",
    "in": "along the probe axis, into the patient",
    "lateral": "across the probe",
}


class RampingPush(Fault):
    """An external force on the probe at its tip, growing at ``rate_n_s`` from the onset.

    ``direction="out"``: along the probe axis, out of the patient (the patient pushing back against the probe); the
    F/T sensor sees it on top of the skin's reaction, the force loop yields to it, and the probe is pushed away.
    ``"lateral"``: across the probe (its x axis), which the impedance resists, so the measured force climbs through
    the envelope. ``"in"``: along the axis into the patient (someone pressing on the probe); a wrist F/T sensor sees
    the push *subtract* from the skin's reaction, so no rule can see it (kept to show that limit; see
    docs/safety.md). The push lasts until the safety layer stops the scan (the person lets go when the robot stops).
    """

    name = "ramping_push"
    category: ClassVar[FaultCategory] = "force"
    stop_rules = (Rule.FORCE, Rule.FORCE_RATE, Rule.PROBE_SPEED)
    description = "ramping push on the probe"

    def __init__(self, rate_n_s: float = 40.0, direction: PushDirection = "out") -> None:
        super().__init__()
        if not (math.isfinite(rate_n_s) and rate_n_s > 0):
            raise FaultInjectionError(f"rate_n_s={rate_n_s} must be a finite number > 0")
        if direction not in ("out", "in", "lateral"):
            raise FaultInjectionError(f"direction={direction!r} is not known; allowed: out, in, lateral")
        self.rate_n_s, self.direction = rate_n_s, direction
        self.name = f"ramping_push_{direction}"
        self.description = f"ramping push on the probe, {rate_n_s:g} N/s, {_PUSH_WORDS[direction]}"
        self._job: ScanJob | None = None

    def inject(self, rig: FaultRig, job: ScanJob) -> None:
        self._job = job
        rig.robot.pushes.append(self)

    def apply(self, sim: Any, obs: Observation | None) -> FloatArray:
        """Apply this tick's push before the physics step (PyBullet clears external forces after each step)."""
        import pybullet as pb

        if obs is None or self._job is None:
            return np.zeros(3)
        if self.onset_s is None:
            self.onset_s = obs.time_s
        if self._job.monitor.latched:
            return np.zeros(3)
        magnitude = self.rate_n_s * (obs.time_s - self.onset_s)
        R = obs.R_world_probe
        direction = {"out": -R[:, 2], "in": R[:, 2], "lateral": R[:, 0]}[self.direction]
        force = magnitude * direction
        pb.applyExternalForce(
            sim.robot_id, sim.probe_link, force.tolist(), obs.p_world_probe_m.tolist(), pb.WORLD_FRAME,
            physicsClientId=sim.client_id,
        )  # fmt: skip
        return force


class RunawayReference:
    """The scan procedure behind a wrapper (a pass-through until ``arm``) whose sweep force reference then runs away
    at ``rate_n_s`` (a fault in the reference path: a wrong preset or gain schedule). The rest of the procedure is
    the real one."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.rate_n_s: float | None = None
        self.from_s = 0.0

    def arm(self, rate_n_s: float, from_s: float) -> None:
        self.rate_n_s, self.from_s = rate_n_s, from_s

    def step(self, obs: Observation, dt_s: float) -> Any:
        ref = self.inner.step(obs, dt_s)
        if self.rate_n_s is not None and self.inner.status.phase is ScanPhase.SWEEP:
            ref.force_n[0] = self.inner.target_force_n + self.rate_n_s * (obs.time_s - self.from_s)
        return ref

    def __getattr__(self, name: str) -> Any:
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)


class RunawayForce(Fault):
    """The robot's own push ramps: the sweep's force reference climbs at ``rate_n_s`` (below the rate limit), so the
    force envelope must warn at 18 N and stop at 25 N. (The QP's force bound is also 25 N.)"""

    name = "runaway_force"
    category: ClassVar[FaultCategory] = "force"
    stop_rules = (Rule.FORCE,)
    description = "ramping push by the robot (force reference runs away)"

    def __init__(self, rate_n_s: float = 20.0) -> None:
        super().__init__()
        self.rate_n_s = rate_n_s
        self.description = f"ramping push by the robot: force reference runs away at {rate_n_s:g} N/s"

    def inject(self, rig: FaultRig, job: ScanJob) -> None:
        if rig.procedure is None:
            raise FaultInjectionError("the runaway-force fault needs a job built from rigged parts (rig_parts)")
        self.onset_s = rig.robot.time_s
        rig.procedure.arm(self.rate_n_s, self.onset_s)


class RigidObstacle(Fault):
    """A rigid box across the sweep path: its near side ``gap_mm`` ahead of the probe's leading side (negative:
    under the face), its top ``height_mm`` above the probe face, which the press has sunk below the skin.

    The default is a rigid step under the leading 2 mm of the face, 0.2 mm proud of it, with a contact stiffness
    of 1e5 N/m (20 × the back's): the face lands on rigid material within one physics step, the force spike of the
    issue (measured: 10 → 70 N in one step). A box *ahead* of the probe (``gap_mm > 0``) does not make a spike at
    sweep speed: the compliant sweep impedance lets the probe stall against it (see docs/safety.md).
    ``stiffness_n_m=None`` uses PyBullet's constraint contact, whose push-out of the overlap is an impulse."""

    name = "rigid_obstacle"
    category: ClassVar[FaultCategory] = "force"
    stop_rules = (Rule.FORCE, Rule.FORCE_RATE, Rule.TORQUE_TILT, Rule.TORQUE_TWIST)
    description = "rigid obstacle under the probe (force spike)"

    def __init__(
        self,
        gap_mm: float = -2.0,
        height_mm: float = 0.2,
        depth_mm: float = 15.0,
        length_mm: float = 20.0,
        width_mm: float = 60.0,
        stiffness_n_m: float | None = 1.0e5,
    ) -> None:
        super().__init__()
        self.gap_mm, self.height_mm, self.depth_mm = gap_mm, height_mm, depth_mm
        self.length_mm, self.width_mm, self.stiffness_n_m = length_mm, width_mm, stiffness_n_m
        self.body_id: int | None = None
        self.first_touch_s: float | None = None
        if gap_mm > 0:
            self.description = f"rigid step {height_mm:g} mm high, {gap_mm:g} mm ahead of the probe"

    def inject(self, rig: FaultRig, job: ScanJob) -> None:
        import pybullet as pb

        robot = rig.robot
        sim = robot.inner
        obs = robot.true_observation or sim.get_observation()
        c = sim.client_id
        # The box is placed in the probe's own frame (the world's truth, not the system's surface fit): its near
        # side ahead of the probe's leading side along the sweep direction (probe +y), its top along the probe axis.
        shape = pb.getCollisionShapeData(sim.robot_id, sim.probe_link, physicsClientId=c)[0]
        reach_m = 0.5 * float(np.asarray(shape[3])[1])  # the probe's collision box, centred on its axis
        length, width = self.length_mm / 1e3, self.width_mm / 1e3
        R = obs.R_world_probe
        ahead, n = R[:, 1], -R[:, 2]
        top = self.height_mm / 1e3  # above the face, along the outward normal
        bottom = top - (self.height_mm + self.depth_mm) / 1e3
        centre = obs.p_world_probe_m + (reach_m + self.gap_mm / 1e3 + length / 2) * ahead + 0.5 * (top + bottom) * n
        half_extents = [width / 2, length / 2, (top - bottom) / 2]
        quat = _quaternion_xyzw(R)
        box = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half_extents, physicsClientId=c)
        visual = pb.createVisualShape(
            pb.GEOM_BOX, halfExtents=half_extents, rgbaColor=(0.3, 0.3, 0.35, 1), physicsClientId=c
        )
        body = pb.createMultiBody(0.0, box, visual, centre.tolist(), quat, physicsClientId=c)
        if self.stiffness_n_m is not None:
            pb.changeDynamics(
                body, -1, contactStiffness=self.stiffness_n_m, contactDamping=0.01 * self.stiffness_n_m,
                physicsClientId=c,
            )  # fmt: skip
        self.body_id = body
        robot.obstacle_ids.append(body)
        self.onset_s = sim.time_s  # the box is there from the next tick's physics step on

    def touching(self, rig: FaultRig) -> bool:
        import pybullet as pb

        sim = rig.robot.inner
        if self.body_id is None or not sim.is_connected:
            return False
        return bool(pb.getContactPoints(sim.robot_id, self.body_id, sim.probe_link, -1, physicsClientId=sim.client_id))


def _quaternion_xyzw(R: FloatArray) -> list[float]:
    from scipy.spatial.transform import Rotation

    return [float(v) for v in Rotation.from_matrix(R).as_quat()]
