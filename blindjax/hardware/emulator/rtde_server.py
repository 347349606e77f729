"""The RTDE server (port 30004), protocol v2: protocol and controller version, output and input
recipes over `fields.OUTPUT_FIELDS` and `fields.input_type`, start/pause, input packages, and
the output packages the controller's loop sends at each client's rate (`send_outputs`).

Every function takes the `ControllerEmulator` it serves as `emu`."""

from __future__ import annotations

import select
import threading

import numpy as np

from blindjax.hardware import protocol as rt
from blindjax.hardware.emulator.fields import OUTPUT_FIELDS, input_type, nan_like


class RTDEClient:
    """One RTDE connection: its output and input recipes (id -> (names, types)), whether it
    streams, and every how many controller steps it gets a data package."""

    def __init__(self, sock):
        self.sock = sock
        self.outputs: dict[int, tuple[list[str], list[str]]] = {}
        self.inputs: dict[int, tuple[list[str], list[str]]] = {}
        self.started = False
        self.every = 1
        self.send_lock = threading.Lock()
        self.next_output = 1  # outputs and inputs number their recipes apart (as URControl)
        self.next_input = 1
        self.dropped = 0  # data packages not sent: the client was not reading (frozen)

    def reply(self, kind, payload=b""):
        with self.send_lock:
            self.sock.sendall(rt.message(kind, payload))


def serve_rtde(emu, conn):
    cl = RTDEClient(conn)
    emu.clients.append(cl)
    try:
        while not emu.stopping.is_set():
            kind, payload = rt.recv_message(conn)
            _message(emu, cl, kind, payload)
    finally:
        emu.clients.remove(cl)


def _message(emu, cl, kind, payload):
    if kind == rt.REQUEST_PROTOCOL_VERSION:
        cl.reply(kind, bytes([1 if payload[:2] in (b"\x00\x01", b"\x00\x02") else 0]))
    elif kind == rt.GET_URCONTROL_VERSION:
        cl.reply(kind, np.array(emu.config.version, ">u4").tobytes())
    elif kind == rt.SETUP_OUTPUTS:
        freq = float(np.frombuffer(payload[:8], ">f8")[0])
        names = [n for n in payload[8:].decode().split(",") if n]  # ur-rtde ends with ","
        types = [OUTPUT_FIELDS[n][0] if n in OUTPUT_FIELDS else "NOT_FOUND" for n in names]
        rid = cl.next_output
        cl.next_output += 1
        if "NOT_FOUND" not in types:
            cl.outputs[rid] = (names, types)
            cl.every = max(1, round(emu.config.frequency / freq)) if freq > 0 else 1
        cl.reply(kind, bytes([rid if "NOT_FOUND" not in types else 0]) + ",".join(types).encode())
    elif kind == rt.SETUP_INPUTS:
        names = [n for n in payload.decode().split(",") if n]
        types = [input_type(n) or "NOT_FOUND" for n in names]
        rid = cl.next_input
        cl.next_input += 1
        ok = "NOT_FOUND" not in types
        if ok:
            cl.inputs[rid] = (names, types)
        cl.reply(kind, bytes([rid if ok else 0]) + ",".join(types).encode())
    elif kind == rt.START:
        cl.started = True
        cl.reply(kind, b"\x01")
    elif kind == rt.PAUSE:
        cl.started = False
        cl.reply(kind, b"\x01")
    elif kind == rt.DATA_PACKAGE:
        rid = payload[0]
        if rid in cl.inputs:
            names, types = cl.inputs[rid]
            if rt.struct_of(types).size != len(payload) - 1:
                raise ValueError(f"input recipe {rid}: {len(payload) - 1} bytes for {names}")
            emu.write_inputs(names, rt.unpack_values(types, payload[1:]))


def send_outputs(emu, cl):
    with emu.lock:
        packets = []
        for rid, (names, types) in cl.outputs.items():
            values = [OUTPUT_FIELDS[n][1](emu.state) for n in names]
            if emu.state.nan:
                values = [nan_like(t, v) for t, v in zip(types, values)]
            packets.append(bytes([rid]) + rt.pack_values(types, values))
    try:
        # a client that stopped reading (a frozen process) must not stall the controller:
        # drop its packages while its socket buffer is full, as ur-rtde would see a gap
        if not select.select([], [cl.sock], [], 0)[1]:
            cl.dropped += len(packets)
            return
        for p in packets:
            cl.reply(rt.DATA_PACKAGE, p)
    except (OSError, ValueError):
        cl.started = False
