"""The dashboard server (port 29999): one answer a line, for the queries ur-rtde and the
backend's pre-flight make; "stop" stops the program. `emu` is the `ControllerEmulator` served."""

from __future__ import annotations

from blindjax.hardware import protocol as rt


def serve_dashboard(emu, conn):
    conn.sendall(b"Connected: Universal Robots Dashboard Server\n")
    buf = b""
    while not emu.stopping.is_set():
        chunk = conn.recv(4096)
        if not chunk:
            return
        buf += chunk
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            text = line.decode(errors="replace").strip()
            emu.dashboard_log.append(text)
            conn.sendall((answer(emu, text) + "\n").encode())


def answer(emu, text: str) -> str:
    v = ".".join(map(str, emu.config.version))
    low = text.lower()
    s = emu.state
    with emu.lock:
        running = s.runtime_state == rt.RUNTIME_PLAYING
        safety = rt.SAFETY_MODES.get(s.safety_mode, "UNDEFINED_SAFETY_MODE")
        answers = {
            "polyscopeversion": f"URSoftware {v} (Dec 15 2026)", "version": v,
            "is in remote control": "true" if s.remote_control else "false",
            "robotmode": "Robotmode: " + rt.ROBOT_MODES.get(s.robot_mode, "NO_CONTROLLER"),
            "safetystatus": "Safetystatus: " + safety, "safetymode": "Safetymode: " + safety,
            "programstate": ("PLAYING" if running else "STOPPED") + " <unnamed>",
            "running": f"Program running: {'true' if running else 'false'}",
            "stop": "Stopped", "power on": "Powering on", "brake release": "Brake releasing",
            "close safety popup": "closing safety popup",
            "unlock protective stop": "Protective stop releasing",
            "get serial number": "20265000000", "get robot model": "UR10",
        }
        if low == "stop":
            emu.program_stop("dashboard")
    return answers.get(low, f"could not understand: '{text}'")
