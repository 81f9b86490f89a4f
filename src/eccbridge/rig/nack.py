"""Readable NACKs: which field of the command, its value, and the range the device allows.

The device says only ``E_OUT_OF_RANGE`` and the field's index (spec §5); the host knows the
command it sent, so it can name the field and its value, and the limits of the spec (section 4)
give the allowed range: ``device refused SET_SPEED: E_OUT_OF_RANGE: speed0_rad_s = 99 rad/s is
outside the allowed [-40, 40] rad/s`` rather than ``(detail 1)``.
"""

from __future__ import annotations

from enum import IntEnum

from eccbridge import protocol as p

MAX_SPEED_RAD_S = 40.0
"""The firmware's ``MAX_SPEED_RAD_S`` (spec §4, ``SET_SPEED``)."""
_SPEED_RANGE = f"[-{MAX_SPEED_RAD_S:g}, {MAX_SPEED_RAD_S:g}]"

# (message type, field) -> (allowed, unit); ranges from docs/protocol.md section 4
LIMITS: dict[tuple[p.MsgType, str], tuple[str, str]] = {
    (p.MsgType.SET_DUTY, "duty0"): ("[-1, 1]", ""),
    (p.MsgType.SET_DUTY, "duty1"): ("[-1, 1]", ""),
    (p.MsgType.SET_SPEED, "speed0_rad_s"): (_SPEED_RANGE, " rad/s"),
    (p.MsgType.SET_SPEED, "speed1_rad_s"): (_SPEED_RANGE, " rad/s"),
    (p.MsgType.SET_PID, "kp"): ("finite and >= 0", ""),
    (p.MsgType.SET_PID, "ki"): ("finite and >= 0", ""),
    (p.MsgType.SET_PID, "kd"): ("finite and >= 0", ""),
    (p.MsgType.SET_PID, "kff"): ("finite and >= 0", ""),
    (p.MsgType.SET_WATCHDOG, "timeout_ms"): ("50..10000", " ms"),
    (p.MsgType.PROFILE_BEGIN, "duration_s"): ("finite and >= 0", " s"),
    (p.MsgType.PROFILE_BEGIN, "options"): ("bits REPEAT (1) and HOLD (2) only", ""),
}


def _name(enum: type[IntEnum], value: int, what: str) -> str:
    try:
        return enum(value).name
    except ValueError:
        return f"{what} {value}"


def _field_detail(msg: p.Message, index: int) -> str:
    fields = type(msg)._fields
    if not 0 <= index < len(fields):
        return f" (field {index})"
    name = fields[index]
    value = msg[index]
    limit = LIMITS.get((p.message_type(msg), name))
    shown = f"{value:g}" if isinstance(value, float) else repr(value)
    if limit is None:
        return f": {name} = {shown} is out of range"
    allowed, unit = limit
    return f": {name} = {shown}{unit} is outside the allowed {allowed}{unit}"


def describe_nack(nack: p.Nack, sent: p.Message | None = None) -> str:
    """A readable reason for a NACK; with the command ``sent``, its offending field and range."""
    name = _name(p.MsgType, nack.cmd_type, "type")
    err = _name(p.ErrorCode, nack.error, "error")
    if sent is not None and nack.error == p.ErrorCode.E_OUT_OF_RANGE:
        return f"device refused {name}: {err}{_field_detail(sent, nack.detail)}"
    if isinstance(sent, p.ProfileData) and nack.error == p.ErrorCode.E_PROFILE_ORDER:
        return f"device refused {name}: {err} (point {nack.detail}: {_points(sent)})"
    detail = f" (detail {nack.detail})" if nack.detail else ""
    return f"device refused {name}: {err}{detail}"


def _points(msg: p.ProfileData) -> str:
    """The chunk's valid points, for a profile table the device found out of order."""
    pts = msg.points[: msg.count]
    return ", ".join(f"({x:g}, {y:g})" for x, y in pts)
