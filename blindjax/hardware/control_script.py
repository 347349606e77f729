"""ur-rtde's control-script contract, read from the installed library (not from memory).

`RTDEControlInterface` drives the arm by writing a command id into input_int_register_0 (its
arguments into the double registers) and waiting on output_int_register_0, which the uploaded
script sets to READY (1) when it waits for a command and DONE (2) when one finished; the client
then writes id 0 to clear. The ids are private to each ur-rtde version: `command_ids` parses
them from the script text compiled into `librtde.so` (the linker stores the script's lines as
NUL-separated strings, identical lines merged, so each `elif cmd == N:` is followed by the
command's textmsg name or its `# comment`).
"""

from __future__ import annotations

import functools
import importlib.util
import pathlib
import re

READY, DONE = 1, 2
# name in the script -> our name (the commands the emulator and the backend use)
_WANTED = {"movej": "movej", "# servoJ": "servoj", "# speedJ": "speedj", "speed_stop": "speed_stop",
           "servo_stop": "servo_stop", "stopj async=": "stopj", "stopl async=": "stopl",
           "protective_stop": "protective_stop", "set_watchdog": "set_watchdog",
           "Received stop script!": "stop_script", "movel": "movel",
           "get_tcp_offset": "get_tcp_offset"}


def library_path() -> pathlib.Path:
    """The installed `librtde.so*` beside ur-rtde's Python modules."""
    spec = importlib.util.find_spec("rtde_control")
    if spec is None or spec.origin is None:
        raise ImportError("ur-rtde is not installed: pip install 'blindjax[hardware]'")
    libs = sorted(pathlib.Path(spec.origin).parent.glob("librtde.so*"), key=lambda p: len(p.name))
    if not libs:
        raise ImportError(f"no librtde.so beside {spec.origin}")
    return libs[-1]


@functools.cache
def command_ids(path: str | None = None) -> dict[str, int]:
    """{name: id} of the control script's commands (`_WANTED`'s names), parsed from the
    library at `path` (default: the installed one). Raises ValueError when one is missing."""
    blob = pathlib.Path(path or library_path()).read_bytes()
    start = blob.find(b"def process_cmd(cmd):")
    end = blob.find(b"def rtde_control():", start)
    if start < 0 or end < 0:
        raise ValueError(f"{path or library_path()} holds no ur-rtde control script")
    lines = [s.decode(errors="replace") for s in blob[start:end].split(b"\0")]
    ids: dict[str, int] = {}
    for i, line in enumerate(lines[:-1]):
        m = re.fullmatch(r"\s*(?:el)?if cmd == (\d+):(?: #.*)?", line)
        if m is None:
            continue
        nxt = lines[i + 1].strip() if not lines[i + 1].startswith(" ") else lines[i + 1].strip()
        if nxt in _WANTED and _WANTED[nxt] not in ids:
            ids[_WANTED[nxt]] = int(m.group(1))
    missing = sorted(set(_WANTED.values()) - set(ids))
    if missing:
        raise ValueError(f"the control script in {path or library_path()} lacks commands {missing}")
    return ids


__all__ = ["DONE", "READY", "command_ids", "library_path"]
