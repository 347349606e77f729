"""RTDE's wire format (Universal Robots' public RTDE guide, protocol version 2), both ends.

Every message is `>HB` (uint16 size including the 3-byte header, uint8 type) then a payload,
big-endian. Data packages ('U') start with their recipe id. `pack_values`/`unpack_values`
turn a recipe's values into bytes and back by the recipe's type names. The state fields'
codes (robot_mode, safety_mode, safety_status_bits, runtime_state) are the guide's too.
"""

from __future__ import annotations

import socket
import struct

HEADER = struct.Struct(">HB")

REQUEST_PROTOCOL_VERSION = ord("V")
GET_URCONTROL_VERSION = ord("v")
TEXT_MESSAGE = ord("M")
DATA_PACKAGE = ord("U")
SETUP_OUTPUTS = ord("O")
SETUP_INPUTS = ord("I")
START = ord("S")
PAUSE = ord("P")

TYPE_FORMATS = {"INT32": "i", "UINT32": "I", "UINT64": "Q", "DOUBLE": "d", "VECTOR3D": "3d",
                "VECTOR6D": "6d", "VECTOR6INT32": "6i", "VECTOR6UINT32": "6I", "UINT8": "B",
                "BOOL": "?"}
TYPE_WIDTH = {"VECTOR3D": 3, "VECTOR6D": 6, "VECTOR6INT32": 6, "VECTOR6UINT32": 6}


# robot_mode, safety_mode and runtime_state values; safety_status_bits' bits (the RTDE guide).
ROBOT_MODES = {-1: "NO_CONTROLLER", 0: "DISCONNECTED", 1: "CONFIRM_SAFETY", 2: "BOOTING",
               3: "POWER_OFF", 4: "POWER_ON", 5: "IDLE", 6: "BACKDRIVE", 7: "RUNNING",
               8: "UPDATING_FIRMWARE"}
ROBOT_RUNNING = 7
SAFETY_MODES = {1: "NORMAL", 2: "REDUCED", 3: "PROTECTIVE_STOP", 4: "RECOVERY",
                5: "SAFEGUARD_STOP", 6: "SYSTEM_EMERGENCY_STOP", 7: "ROBOT_EMERGENCY_STOP",
                8: "VIOLATION", 9: "FAULT", 10: "VALIDATE_JOINT_ID", 11: "UNDEFINED_SAFETY_MODE",
                12: "AUTOMATIC_MODE_SAFEGUARD_STOP", 13: "SYSTEM_THREE_POSITION_ENABLING_STOP"}
SAFETY_NORMAL = 1
SAFETY_BITS = ("normal", "reduced", "protective_stop", "recovery", "safeguard_stop",
               "system_emergency_stop", "robot_emergency_stop", "emergency_stop", "violation",
               "fault", "stopped_due_to_safety")
PROTECTIVE_BITS = 1 << 2
ESTOP_BITS = (1 << 5) | (1 << 6) | (1 << 7)
RUNTIME_STATES = {0: "STOPPING", 1: "STOPPED", 2: "PLAYING", 3: "PAUSING", 4: "PAUSED", 5: "RESUMING"}
RUNTIME_STOPPED, RUNTIME_PLAYING = 1, 2


def safety_bits_of(mode: int) -> int:
    """The safety_status_bits a controller in safety `mode` reports (one bit per mode, the
    e-stops with the any-e-stop bit 7)."""
    bit = {1: 0, 2: 1, 3: 2, 4: 3, 5: 4, 6: 5, 7: 6, 8: 8, 9: 9, 12: 4, 13: 4}.get(int(mode), 10)
    return (1 << bit) | ((1 << 7) if mode in (6, 7) else 0)


def message(kind: int, payload: bytes = b"") -> bytes:
    """One framed message."""
    return HEADER.pack(HEADER.size + len(payload), kind) + payload


def recv_exact(sock: socket.socket, n: int) -> bytes:
    """Exactly n bytes, or ConnectionError when the peer closes first."""
    buf = bytearray()
    while len(buf) < n:
        chunk = sock.recv(n - len(buf))
        if not chunk:
            raise ConnectionError("peer closed the connection")
        buf += chunk
    return bytes(buf)


def recv_message(sock: socket.socket) -> tuple[int, bytes]:
    """The next (type, payload) from `sock`."""
    size, kind = HEADER.unpack(recv_exact(sock, HEADER.size))
    if size < HEADER.size:
        raise ConnectionError(f"RTDE message of size {size} < {HEADER.size}")
    return kind, recv_exact(sock, size - HEADER.size)


def struct_of(types: list[str]) -> struct.Struct:
    """The `struct.Struct` of one data package's values (recipe id excluded)."""
    return struct.Struct(">" + "".join(TYPE_FORMATS[t] for t in types))


def pack_values(types: list[str], values: list) -> bytes:
    """Values (vectors as sequences) packed by their type names."""
    flat = []
    for t, v in zip(types, values):
        flat.extend(v if t in TYPE_WIDTH else [v])
    return struct_of(types).pack(*flat)


def unpack_values(types: list[str], payload: bytes) -> list:
    """The inverse of `pack_values` (vectors come back as lists)."""
    flat = list(struct_of(types).unpack(payload))
    out, i = [], 0
    for t in types:
        w = TYPE_WIDTH.get(t, 1)
        out.append(flat[i:i + w] if t in TYPE_WIDTH else flat[i])
        i += w
    return out


__all__ = ["DATA_PACKAGE", "ESTOP_BITS", "PROTECTIVE_BITS", "ROBOT_MODES", "ROBOT_RUNNING",
           "RUNTIME_PLAYING", "RUNTIME_STATES", "RUNTIME_STOPPED", "SAFETY_BITS", "SAFETY_MODES",
           "SAFETY_NORMAL", "safety_bits_of", "GET_URCONTROL_VERSION", "HEADER", "PAUSE", "REQUEST_PROTOCOL_VERSION",
           "SETUP_INPUTS", "SETUP_OUTPUTS", "START", "TEXT_MESSAGE", "TYPE_FORMATS", "message",
           "pack_values", "recv_exact", "recv_message", "struct_of", "unpack_values"]
