"""RTDE's wire format (Universal Robots' public RTDE guide, protocol version 2), both ends.

Every message is `>HB` (uint16 size including the 3-byte header, uint8 type) then a payload,
big-endian. Data packages ('U') start with their recipe id. `pack_values`/`unpack_values`
turn a recipe's values into bytes and back by the recipe's type names.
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


__all__ = ["DATA_PACKAGE", "GET_URCONTROL_VERSION", "HEADER", "PAUSE", "REQUEST_PROTOCOL_VERSION",
           "SETUP_INPUTS", "SETUP_OUTPUTS", "START", "TEXT_MESSAGE", "TYPE_FORMATS", "message",
           "pack_values", "recv_exact", "recv_message", "struct_of", "unpack_values"]
