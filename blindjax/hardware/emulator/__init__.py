"""A loopback UR e-Series controller emulator: RTDE (30004), dashboard (29999) and the script
port (30003), with a MuJoCo (C engine) UR10e behind them, for dry runs through `ur-rtde`.

    with EmulatorProcess(EmulatorConfig(host=free_loopback_host()), boxes=[...]) as emu:
        ...  # rtde_receive.RTDEReceiveInterface(host), rtde_control.RTDEControlInterface(host)
        emu.inject("protective_stop"); emu.report(remote_control=False); emu.snapshot()

    python -m blindjax.hardware.emulator scene=NAME_OR_PATH host=127.0.0.1

What is emulated: RTDE protocol v2 (version, controller version 5.15, output/input recipes over
the fields of `fields.OUTPUT_FIELDS`, start/pause, data at the requested frequency up
to 500 Hz); the dashboard queries ur-rtde and the backend's pre-flight make (remote control,
robot mode, safety status, program state, stop); the control script's register handshake
(`control_script`): ready/done in output_int_register_0, movej (trapezoidal joint profile),
servoj, stopj, servo_stop, speed_stop, protective_stop, get_tcp_offset, stop_script and
set_watchdog, which arms the controller's RTDE watchdog as the script does
(`rtde_set_watchdog("input_int_register_0", f, "stop")`: when no input package updates that
register for 1/f s, the program is stopped). A program stop (stop_script, the watchdog, the
dashboard's stop) stops the arm at `program_stop_decel` and removes the watchdog ("all
watchdogs are removed on program stop", the URScript manual).
The reported setup (robot mode, safety mode, Remote Control, speed scaling, payload, TCP:
`EmulatorConfig`, and `report(...)` at run time) can be set apart from the emulated arm so
that every pre-flight refusal can be tested.
Not emulated: every other script command (answered done, logged), script semantics beyond the
register handshake (the uploaded text is stored, not interpreted), the primary/secondary
interfaces' state streams, and the real controller's safety system (faults are injected).

Modules: `config` (`EmulatorConfig`, `FAULTS`), `arm` (the MuJoCo arm), `controller` (`ControllerEmulator`: the arm,
the program, the script's handshake, the watchdog, faults), `fields` (what the controller
reports), the servers `rtde_server`, `dashboard` and `script_port`, `process`
(`EmulatorProcess`), `loopback` (`free_loopback_host`) and `__main__` (the command line).
"""

from blindjax.hardware.emulator.config import FAULTS, PORTS, EmulatorConfig
from blindjax.hardware.emulator.controller import ControllerEmulator
from blindjax.hardware.emulator.loopback import free_loopback_host
from blindjax.hardware.emulator.process import EmulatorProcess

__all__ = ["FAULTS", "PORTS", "ControllerEmulator", "EmulatorConfig", "EmulatorProcess",
           "free_loopback_host"]
