"""Typed configuration of the robots; importing it needs neither PyBullet nor the xArm SDK."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
import numpy.typing as npt

from controller.errors import ConfigError

RobotKind = Literal["sim", "xarm"]

# UFACTORY xArm 6 joint ranges (xarm-python-sdk 1.18.4, XCONF.Robot.JOINT_LIMITS, type XARM6_X4) [rad]; the safety
# layer keeps a margin inside them.
XARM6_JOINT_LIMITS_RAD: tuple[tuple[float, float], ...] = (
    (-2 * math.pi, 2 * math.pi),
    (-2.059488, 2.094395),
    (-3.92699, 0.191986),
    (-2 * math.pi, 2 * math.pi),
    (-1.692969, math.pi),
    (-2 * math.pi, 2 * math.pi),
)

ROBOT_KINDS: tuple[str, ...] = ("sim", "xarm")


@dataclass(frozen=True)
class ContactSettings:
    """Compliant contact of a touched body (PyBullet's contactStiffness / contactDamping / lateralFriction).

    PyBullet multiplies the two bodies' friction coefficients; the probe's is 1, so ``friction`` is the
    coefficient of the probe on this body. A rigid point contact makes a flat probe face rock every step;
    a stiffness of 3e4–3e5 N/m with damping gives a smooth, physically plausible contact.
    """

    stiffness_n_m: float = 1.0e5
    damping_n_s_m: float = 1.0e3
    friction: float = 0.1


@dataclass(frozen=True)
class BoardSpec:
    """A flat board whose face is the plane x = face_x_m (normal along world -x, towards the robot)."""

    name: str = "board"
    face_x_m: float = 0.6
    half_extents_m: tuple[float, float, float] = (0.02, 0.4, 0.6)  # thickness/2, width/2 (y), height/2 (z)
    center_z_m: float = 0.75
    contact: ContactSettings = field(default_factory=ContactSettings)


@dataclass(frozen=True)
class MeshBodySpec:
    """A static triangle mesh (e.g. a phantom's skin) placed at T_world_body (4x4, row-major nested tuples)."""

    name: str
    obj_path: str
    T_world_body: tuple[tuple[float, ...], ...] = ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))
    contact: ContactSettings = field(default_factory=ContactSettings)


class SkinMotion(Protocol):
    """How a soft body moves over the simulated clock: a rigid translation in its own frame (e.g. a breathing
    patient, ``models.phantom.motion.PatientMotion``)."""

    @property
    def is_still(self) -> bool: ...

    def displacement_m(self, t_s: float) -> npt.NDArray[np.float64]:
        """(3,) [m] in the body's frame at ``t_s``."""
        ...

    def velocity_m_s(self, t_s: float) -> npt.NDArray[np.float64]:
        """(3,) [m/s] in the body's frame at ``t_s``."""
        ...


@dataclass(frozen=True)
class SoftSkinSpec:
    """A patient's back as soft tissue: a height field (``skin_heightfield.npz`` of a phantom, patient frame) placed
    at T_world_body, pushing on the probe face as a distributed spring–damper (see ``sim.soft_contact``).
    ``visual_obj_path`` (optional) is drawn in the GUI and snapshots; it takes no part in the physics. ``motion``
    (optional) moves the whole height field over the simulated clock (breathing): the probe feels the skin where it
    is at that instant, and the damping and friction act on the velocity relative to the moving skin."""

    name: str
    heightfield_path: str
    T_world_body: tuple[tuple[float, ...], ...] = ((1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1))
    contact: ContactSettings = field(default_factory=ContactSettings)
    visual_obj_path: str | None = None
    motion: SkinMotion | None = None  # the body's own motion on the sim clock (None: it lies still)


BodySpec = BoardSpec | MeshBodySpec | SoftSkinSpec


@dataclass(frozen=True)
class SimConfig:
    """The PyBullet world: arm, probe, F/T sensor and the touched bodies."""

    gui: bool = False
    dt_s: float = 1e-3  # control and physics period (1 kHz)
    gravity_m_s2: float = 9.81
    base_xyz_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # robot base in the world (on a pedestal)
    q_initial_rad: tuple[float, ...] = (0.0, -0.2, -1.0, 0.0, -0.3, 0.0)
    bodies: tuple[BodySpec, ...] = ()
    # PyBullet's default early exit of its iterative contact solver (residual 1e-7) leaves the contact problem
    # unconverged on some steps, which shows as 0.02 N spikes in the normal force; 1e-10 removes them.
    solver_iterations: int = 100
    solver_residual_threshold: float = 1e-10


@dataclass(frozen=True)
class XArmConfig:
    """The real UFACTORY xArm 6 over its Python SDK (see docs/xarm.md).

    The arm's own protections are set at connect and read back; the driver refuses to run if they differ.
    Its TCP is the probe tip (``tcp_offset_mm_rad``), so its reduced-mode box and speed cap bound the probe.
    """

    address: str = "192.168.1.185"
    servo_rate_hz: float = 200.0  # SDK servo streaming allows 100–250 Hz; the worker ticks at this rate
    # Between ticks a thread sends the last target moved on along its velocity at this rate (the box's servo cycle
    # is 250 Hz and it executes each target at once, so sparse targets move the arm in bursts; streamer.py).
    # 0: only the ticks' own targets are sent.
    stream_rate_hz: float = 250.0
    teach_rate_hz: float = 20.0  # kinesthetic demonstrations in manual mode
    max_joint_speed_rad_s: float = 1.0  # clamps of the integrated servo targets
    max_joint_acc_rad_s2: float = 5.0
    max_tracking_error_rad: float = 0.05  # servo target kept within this of the measured joints
    collision_sensitivity: int = 3  # 1 (least) .. 5; 0 would switch collision detection off and is refused
    reduced_max_tcp_speed_mm_s: float = 50.0
    # [x_max, x_min, y_max, y_min, z_max, z_min] [mm] in the base frame, a little outside the safety layer's box.
    reduced_tcp_boundary_mm: tuple[int, int, int, int, int, int] = (650, 230, 320, -320, 1020, 180)
    tcp_offset_mm_rad: tuple[float, float, float, float, float, float] = (0.0, 0.0, 172.0, 0.0, 0.0, 0.0)
    wrench_source: Literal["ft300", "xarm_ft"] = "ft300"
    ft300_port: str = "/dev/ttyUSB0"
    readback_timeout_s: float = 1.0  # the SDK's properties follow its report stream, which lags the commands
    mode_settle_s: float = 0.1  # the controller needs a moment after set_mode/set_state
    # Zero the F/T sensor at the end of connect (the arm parked, the probe in free air), as a scan needs: the job
    # checks the wrench is ~0 before it moves. Off for teach mode and tests that zero themselves.
    zero_wrench_at_connect: bool = False
    zero_timeout_s: float = 1.0

    def __post_init__(self) -> None:
        if not 100.0 <= self.servo_rate_hz <= 250.0:
            raise ConfigError(f"xarm.servo_rate_hz={self.servo_rate_hz} is outside what the SDK allows: 100–250 Hz")
        if self.stream_rate_hz != 0 and not 100.0 <= self.stream_rate_hz <= 250.0:
            raise ConfigError(f"xarm.stream_rate_hz={self.stream_rate_hz}; allowed 0 (off) or 100–250 Hz (the SDK's)")
        if not 0 < self.teach_rate_hz <= self.servo_rate_hz:
            raise ConfigError(f"xarm.teach_rate_hz={self.teach_rate_hz} must be in (0, servo_rate_hz]")
        if not 1 <= self.collision_sensitivity <= 5:
            raise ConfigError(
                f"xarm.collision_sensitivity={self.collision_sensitivity}; allowed 1–5 (0 disables collision detection)"
            )
        for name in ("max_joint_speed_rad_s", "max_joint_acc_rad_s2", "max_tracking_error_rad", "readback_timeout_s"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"xarm.{name}={getattr(self, name)} must be > 0")
        if not 0 < self.reduced_max_tcp_speed_mm_s <= 250.0:
            raise ConfigError(f"xarm.reduced_max_tcp_speed_mm_s={self.reduced_max_tcp_speed_mm_s}; allowed (0, 250]")
        b = self.reduced_tcp_boundary_mm
        if len(b) != 6 or not (b[0] > b[1] and b[2] > b[3] and b[4] > b[5]):
            raise ConfigError(f"xarm.reduced_tcp_boundary_mm={b} must be [x_max, x_min, y_max, y_min, z_max, z_min]")


@dataclass(frozen=True)
class RobotConfig:
    kind: RobotKind = "sim"
    sim: SimConfig = field(default_factory=SimConfig)
    xarm: XArmConfig = field(default_factory=XArmConfig)
