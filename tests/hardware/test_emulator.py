"""The controller emulator against the real ur-rtde 1.6.5 client: wire format, receive side,
the control script's command ids, moveJ/stopJ through RTDEControlInterface."""

import re
import struct
import time

import numpy as np
import pytest

pytest.importorskip("rtde_control")

import rtde_control  # noqa: E402
import rtde_receive  # noqa: E402

from blindjax.hardware import control_script, protocol  # noqa: E402
from blindjax.hardware.emulator import EmulatorConfig, EmulatorProcess, free_loopback_host  # noqa: E402

pytestmark = pytest.mark.quiet_cpu  # the emulator runs in real time

Q_START = (0.0, -1.57, 1.57, -1.57, -1.57, 0.0)


def test_data_package_layout_matches_the_rtde_guide():
    # The guide's layout written out by hand: big-endian, vectors as consecutive doubles.
    types = ["DOUBLE", "VECTOR6D", "INT32", "UINT32", "VECTOR6INT32", "BOOL", "UINT8", "UINT64"]
    values = [1.5, [1, 2, 3, 4, 5, 6.5], -3, 7, [1, -2, 3, -4, 5, -6], True, 200, 2**40]
    expected = (struct.pack(">d", 1.5) + struct.pack(">6d", 1, 2, 3, 4, 5, 6.5) + struct.pack(">i", -3)
                + struct.pack(">I", 7) + struct.pack(">6i", 1, -2, 3, -4, 5, -6) + b"\x01" + b"\xc8"
                + struct.pack(">Q", 2**40))
    packed = protocol.pack_values(types, values)
    assert packed == expected
    assert protocol.unpack_values(types, packed) == values
    assert protocol.message(ord("S")) == b"\x00\x03S"


def test_command_ids_are_the_installed_scripts():
    # Independent of command_ids' line walk: a regex over the raw library bytes, each id's
    # branch followed (within the next string) by the command's name.
    blob = control_script.library_path().read_bytes()
    ids = control_script.command_ids()
    for name, marker in (("movej", b"movej"), ("servoj", b"# servoJ"), ("stopj", b"stopj async="),
                         ("servo_stop", b"servo_stop"), ("stop_script", b"Received stop script!")):
        pattern = rb"if cmd == (\d+):\x00\s*" + re.escape(marker) + rb"\x00"
        found = {int(m) for m in re.findall(pattern, blob)}
        assert found == {ids[name]}, (name, found, ids[name])
    assert (ids["movej"], ids["servoj"], ids["stopj"], ids["stop_script"]) == (1, 11, 34, 255)


@pytest.fixture(scope="module")
def emulator():
    host = free_loopback_host()
    with EmulatorProcess(EmulatorConfig(host=host, q_start=Q_START)) as emu:
        yield host, emu


def test_receive_interface_streams_at_500_hz(emulator):
    host, _ = emulator
    r = rtde_receive.RTDEReceiveInterface(host, 500.0, ["timestamp", "actual_q", "actual_qd",
                                                        "actual_current", "safety_status_bits"])
    try:
        np.testing.assert_allclose(r.getActualQ(), Q_START, atol=1e-3)
        t0, w0 = r.getTimestamp(), time.monotonic()
        time.sleep(0.5)
        rate = (r.getTimestamp() - t0) / (time.monotonic() - w0)
        assert 0.8 < rate < 1.2, rate  # controller seconds per wall second (real time)
        assert r.getSafetyStatusBits() == 1  # normal
        assert r.isConnected()
    finally:
        r.disconnect()


def test_movej_and_stopj_through_the_control_interface(emulator):
    host, emu = emulator
    r = rtde_receive.RTDEReceiveInterface(host, 500.0, ["timestamp", "actual_q", "actual_qd"])
    c = rtde_control.RTDEControlInterface(host)
    try:
        snap = emu.snapshot()
        assert "def rtde_control():" in snap["script"]  # the uploaded program arrived whole
        assert "is in remote control" in snap["dashboard"]
        target = list(Q_START)
        target[0] += 0.15
        assert c.moveJ(target, 0.5, 1.0)  # blocking: returns when the script reports done
        np.testing.assert_allclose(r.getActualQ(), target, atol=2e-3)
        far = list(target)
        far[0] += 1.0
        assert c.moveJ(far, 0.3, 1.0, True)  # asynchronous
        time.sleep(0.4)
        c.stopJ(2.0)  # returns None in 1.6.5
        time.sleep(0.5)
        q = np.asarray(r.getActualQ())
        assert target[0] + 0.02 < q[0] < far[0] - 0.3  # stopped on the way
        assert np.max(np.abs(r.getActualQd())) < 0.02
        cmds = [(x["name"], x["args"][:8]) for x in emu.snapshot()["commands"]]
        assert [n for n, _ in cmds] == ["movej", "movej", "stopj"]
        np.testing.assert_allclose(cmds[0][1], target + [0.5, 1.0])
        np.testing.assert_allclose(cmds[2][1][0], 2.0)
    finally:
        c.stopScript()
        c.disconnect()
        r.disconnect()


def test_a_default_receive_interface_gets_every_variable_it_asks_for(emulator):
    # what a user's own ur-rtde script does: RTDEReceiveInterface(host), no variable list
    host, emu = emulator
    r = rtde_receive.RTDEReceiveInterface(host)
    try:
        np.testing.assert_allclose(r.getActualQ(), emu.snapshot()["q"], atol=1e-3)  # at rest
        assert r.getPayload() == 0.0 and list(r.getPayloadCog()) == [0.0, 0.0, 0.0]
        assert r.getRobotMode() == protocol.ROBOT_RUNNING and r.getSafetyMode() == protocol.SAFETY_NORMAL
    finally:
        r.disconnect()


def test_a_port_in_use_is_named_with_another_host_to_try(emulator):
    from blindjax.hardware.emulator import ControllerEmulator

    host, _ = emulator
    with pytest.raises(OSError, match=rf"port 30004 on {re.escape(host)} is in use.*host=127\."):
        ControllerEmulator(EmulatorConfig(host=host)).start()
