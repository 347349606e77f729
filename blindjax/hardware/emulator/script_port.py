"""The script port (30003): a program uploaded as text, run once it has arrived whole (no more
bytes for 50 ms, or the connection closed). `emu` is the `ControllerEmulator` served."""

from __future__ import annotations


def serve_script(emu, conn):
    conn.settimeout(0.05)
    data = b""
    while not emu.stopping.is_set():
        try:
            chunk = conn.recv(65536)
        except TimeoutError:
            if data:  # the program arrived whole: run it
                emu.run_program(data.decode(errors="replace"))
                data = b""
            continue
        if not chunk:
            break
        data += chunk
    if data:
        emu.run_program(data.decode(errors="replace"))
