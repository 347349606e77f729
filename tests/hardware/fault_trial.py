"""Fault trials through ur-rtde against the emulator, in a process of their own.

    python tests/hardware/fault_trial.py LOG_DIR CASE [CASE ...]   -> one JSON line per case

`test_rtde_backend` runs the cases here so that a crash inside ur-rtde's C++ client (it has
aborted the process on a dropped connection) fails those cases instead of the pytest run,
and so that signals reach a process of their own. Each case starts its own emulator and
backend, sends one 1.2 rad base turn (0.3 rad/s) and, 1 s after the moveJ reached the
controller, does what its name says:
  protective_stop, emergency_stop, nan, drop_connection   the emulator injects that fault
  sigint, sigterm    this process sends itself the signal (as Ctrl-C or `kill` would)
  freeze             a helper process stops this one (SIGSTOP) for FREEZE_S, then continues it:
                     a frozen client; only the controller's watchdog can stop the arm
The JSON: case, reason, message, the logged samples' t and phase, the backend's missed-sample
count, dt, the event kinds, the fault event, the emulator's commands and events, and how far
the arm moved in 0.3 s once the controller had it at rest after the trial (moved_after).
"""

import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from blindjax.hardware.emulator import EmulatorConfig, EmulatorProcess, free_loopback_host
from blindjax.hardware.faults import HardwareFault, Interrupted
from blindjax.hardware.rtde_backend import RTDEBackend, RTDEConfig
from blindjax.hardware.signal_log import read_log
from blindjax.robot import ur10e
from blindjax.world.grid import VoxelGrid

Q0 = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])
FREEZE_S = 2.0
TEST_WATCHDOGS = {"watchdog_s": 0.25, "controller_watchdog_s": 0.25}
"""Both watchdogs at their cap: the emulator shares the loaded 2-core CPU with the client (on
a real controller its clock does not stall), and a stall of 0.1 s tripped the defaults."""
SIGNALS = {"sigint": signal.SIGINT, "sigterm": signal.SIGTERM}


def _when_moving(emu, act):
    """Run act() 1 s after the first movej reached the controller (in a thread)."""
    def wait():
        deadline = time.monotonic() + 60.0
        while not any(c["name"] == "movej" for c in emu.snapshot()["commands"]):
            if time.monotonic() > deadline:
                return
            time.sleep(0.02)
        time.sleep(1.0)
        act()

    threading.Thread(target=wait, daemon=True).start()


def _wait_for_rest(emu, timeout_s: float = 5.0):
    """Until the emulated controller has no program running and its arm is at rest (after a
    dropped connection its watchdog, not the client, ends the motion)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        snap = emu.snapshot()
        if snap["runtime_state"] != 2 and max(abs(v) for v in snap["qd"]) < 1e-3:
            return
        time.sleep(0.02)


def _freeze_me():
    code = (f"import os, signal, time; os.kill({os.getpid()}, signal.SIGSTOP); "
            f"time.sleep({FREEZE_S}); os.kill({os.getpid()}, signal.SIGCONT)")
    subprocess.Popen([sys.executable, "-c", code])


def run_case(case: str, log_dir: str, grid, robot) -> dict:
    host = free_loopback_host()
    with EmulatorProcess(EmulatorConfig(host=host, q_start=tuple(Q0))) as emu:
        backend = RTDEBackend(grid, robot, RTDEConfig(host=host, log_dir=os.path.join(log_dir, case),
                                                      **TEST_WATCHDOGS))
        backend.connect()
        if case in SIGNALS:
            _when_moving(emu, lambda: os.kill(os.getpid(), SIGNALS[case]))
        elif case == "freeze":
            _when_moving(emu, _freeze_me)
        else:
            _when_moving(emu, lambda: emu.inject(case))
        target = Q0.copy()
        target[0] += 1.2
        out = {"case": case, "reason": None, "message": "", "stop": ""}
        try:
            backend(np.stack([Q0, target])[None], np.array([2]), None, None)
        except HardwareFault as err:
            out.update(reason=err.reason, message=str(err), stop=err.stop)
        except Interrupted as err:
            out.update(reason=err.reason, message=str(err), stop=getattr(err, "stop", ""))
        _wait_for_rest(emu)
        q_before = np.asarray(emu.snapshot()["q"])
        time.sleep(0.3)
        snap = emu.snapshot()
        out["moved_after"] = float(np.max(np.abs(np.asarray(snap["q"]) - q_before)))
        out["emulator_commands"] = [c["name"] for c in snap["commands"]]
        out["emulator_events"] = snap["events"]
        out["runtime_state"] = snap["runtime_state"]
        backend.close()
    samples, events = read_log(backend.log_dir)
    fault = next((e for e in events if e["kind"] == "fault"), {})
    out.update(t=samples["t"].tolist(), phase=samples["phase"].tolist(),
               q_finite=bool(np.all(np.isfinite(samples["q"][samples["phase"] != "stop"]))),
               missed=backend.missed, dt=backend.observer.dt, events=[e["kind"] for e in events],
               fault={k: v for k, v in fault.items() if k != "call"})
    return out


def main(log_dir: str, cases: list[str]):
    grid = VoxelGrid.create([-1.0, -1.0, -0.2], [10, 10, 10], 0.2)
    robot = ur10e()
    for case in cases:
        print(json.dumps(run_case(case, log_dir, grid, robot), default=str), flush=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
