"""What the xArm's codes mean for the driver: each maps to one defined ``XArmState`` (listed in docs/xarm.md).

Three kinds of code: the int an SDK call returns (API code), the controller's error code and its warning code
(both from ``get_err_warn_code`` or the ``error_code`` / ``warn_code`` properties). Titles follow the SDK's
``xarm/core/config/x_code.py`` (1.18.4).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass


class XArmState(enum.Enum):
    DISCONNECTED = "disconnected"  # never connected, or disconnect() was called
    IDLE = "idle"  # connected, protections set and read back, not streaming
    STREAMING = "streaming"  # servo mode (1): joint targets streamed at servo_rate_hz
    TEACHING = "teaching"  # manual mode (2): the arm is moved by hand; no commands
    CONNECTION_LOST = "connection_lost"  # the SDK lost the controller; the arm's own stop holds it
    PROTECTIVE_STOP = "protective_stop"  # collision, limit, boundary or speed stop; reset by a person
    EMERGENCY_STOP = "emergency_stop"  # an e-stop button or IO; release it on the hardware, then reset
    SERVO_FAULT = "servo_fault"  # a joint drive failed; usually needs a power cycle
    SENSOR_FAULT = "sensor_fault"  # the arm's F/T sensor (or its bus) failed
    CONTROLLER_FAULT = "controller_fault"  # any other controller error, including codes not listed here

    @property
    def is_fault(self) -> bool:
        return self in _FAULTS

    @property
    def commandable(self) -> bool:
        return self is XArmState.STREAMING


_FAULTS = frozenset(
    {
        XArmState.CONNECTION_LOST,
        XArmState.PROTECTIVE_STOP,
        XArmState.EMERGENCY_STOP,
        XArmState.SERVO_FAULT,
        XArmState.SENSOR_FAULT,
        XArmState.CONTROLLER_FAULT,
    }
)


@dataclass(frozen=True)
class CodeInfo:
    code: int
    title: str
    state: XArmState | None  # None: no change of state (a warning, or success)


def _table(state: XArmState, entries: dict[int, str]) -> dict[int, CodeInfo]:
    return {code: CodeInfo(code, title, state) for code, title in entries.items()}


CONTROLLER_ERRORS: dict[int, CodeInfo] = {
    **_table(
        XArmState.EMERGENCY_STOP,
        {
            1: "Emergency Stop Button on the controller pushed",
            2: "Emergency IO of the control box triggered",
            3: "Emergency Stop Button of the three-state switch pressed",
        },
    ),
    **_table(
        XArmState.SERVO_FAULT, {10: "Servo motor error", **{10 + j: f"Servo motor {j} error" for j in range(1, 8)}}
    ),
    **_table(
        XArmState.SENSOR_FAULT,
        {
            18: "Force torque sensor communication error",
            50: "Six-axis F/T sensor read error",
            51: "Six-axis F/T sensor set mode error",
            52: "Six-axis F/T sensor set zero error",
            53: "Six-axis F/T sensor overloaded or reading beyond its limit",
        },
    ),
    **_table(
        XArmState.PROTECTIVE_STOP,
        {
            22: "Self-collision error",
            23: "Joint angle exceeds limit",
            24: "Speed exceeds limit",
            30: "Feedback speed exceeds limit",
            31: "Collision caused abnormal current",
            35: "Safety boundary limit",
            37: "Abnormal movement in manual mode",
            60: "Linear speed exceeded limit in servo_j mode",
        },
    ),
    **_table(
        XArmState.CONTROLLER_FAULT,
        {
            19: "End effector communication error",
            21: "Kinematic error",
            25: "Planning error",
            26: "Linux RT error",
            27: "Command reply error",
            28: "End module communication error",
            32: "Three-point circle calculation error",
            33: "Controller GPIO error",
            34: "Recording timeout",
            36: "Too many delay commands",
            38: "Abnormal joint angle",
            39: "Power board master/slave IC communication error",
            40: "No solution for an error-free joint trajectory",
            41: "Friction file invalid",
            42: "Calibration file invalid",
            110: "Arm base board communication error",
            111: "Control box external RS-485 device communication error",
        },
    ),
}

CONTROLLER_WARNINGS: dict[int, CodeInfo] = _table(
    # Warnings do not stop the arm; the driver reports them and keeps its state.
    XArmState.STREAMING,
    {
        11: "Controller command cache full (commands sent faster than executed)",
        12: "User instruction parameter error",
        13: "User command control code does not exist",
        14: "User instruction has no solution",
        15: "Modbus command buffer full",
    },
)

API_CODES: dict[int, CodeInfo] = {
    0: CodeInfo(0, "done", None),
    -1: CodeInfo(-1, "not connected", XArmState.CONNECTION_LOST),
    -2: CodeInfo(-2, "not ready (not enabled, or state not set)", None),
    -3: CodeInfo(-3, "API exception (a parameter is wrong)", None),
    -8: CodeInfo(-8, "joint target out of range", None),
    -9: CodeInfo(-9, "emergency stop", XArmState.EMERGENCY_STOP),
    1: CodeInfo(1, "the controller has an uncleared error", None),  # the error code says which state
    2: CodeInfo(2, "the controller has an uncleared warning", None),  # the call was still carried out
    3: CodeInfo(3, "reply timeout", XArmState.CONNECTION_LOST),
    4: CodeInfo(4, "TCP reply length error", XArmState.CONNECTION_LOST),
    5: CodeInfo(5, "TCP reply sequence error", XArmState.CONNECTION_LOST),
    6: CodeInfo(6, "TCP protocol flag error", XArmState.CONNECTION_LOST),
    7: CodeInfo(7, "TCP reply does not match the command", XArmState.CONNECTION_LOST),
    8: CodeInfo(8, "send error", XArmState.CONNECTION_LOST),
    9: CodeInfo(9, "not ready to move", None),
    10: CodeInfo(10, "result invalid or execution failed", None),
    11: CodeInfo(11, "other error", None),
    12: CodeInfo(12, "parameter error", None),
}

API_OK = frozenset({0, 2})  # 2: done, but a warning is pending
API_HAS_ERROR = 1


def controller_error(code: int) -> CodeInfo:
    """The state for a controller error code; an unknown non-zero code is a controller fault."""
    return CONTROLLER_ERRORS.get(code, CodeInfo(code, f"Unlisted controller error {code}", XArmState.CONTROLLER_FAULT))


def controller_warning(code: int) -> CodeInfo:
    return CONTROLLER_WARNINGS.get(code, CodeInfo(code, f"Unlisted controller warning {code}", XArmState.STREAMING))


def api_code(code: int) -> CodeInfo:
    return API_CODES.get(code, CodeInfo(code, f"unlisted API code {code}", None))
