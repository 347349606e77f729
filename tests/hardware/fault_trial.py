"""One fault-injection trial through ur-rtde against the emulator, in its own process.

    python tests/hardware/fault_trial.py FAULT LOG_DIR   -> one JSON line on stdout

`test_rtde_backend` runs the trial here so that a crash inside ur-rtde's C++ client (it has
aborted the process on a dropped connection) fails one test instead of the whole pytest run.
The JSON: reason, message, the logged samples' t, the backend's missed-sample count, the
event kinds and the fault event's t.
"""

import json
import sys
import threading
import time

import numpy as np

from blindjax.hardware.emulator import EmulatorConfig, EmulatorProcess, free_loopback_host
from blindjax.hardware.rtde_backend import HardwareFault, RTDEBackend, RTDEConfig
from blindjax.hardware.signal_log import read_log
from blindjax.robot import ur10e
from blindjax.world.grid import VoxelGrid

Q0 = np.array([0.0, -1.57, 1.57, -1.57, -1.57, 0.0])


def main(fault: str, log_dir: str) -> dict:
    host = free_loopback_host()
    grid = VoxelGrid.create([-1.0, -1.0, -0.2], [10, 10, 10], 0.2)
    with EmulatorProcess(EmulatorConfig(host=host, q_start=tuple(Q0))) as emu:
        backend = RTDEBackend(grid, ur10e(), RTDEConfig(host=host, log_dir=log_dir))
        backend.connect()

        def inject_once_moving():  # 1 s after the moveJ reached the controller
            deadline = time.monotonic() + 30.0
            while not emu.snapshot()["commands"] and time.monotonic() < deadline:
                time.sleep(0.05)
            time.sleep(1.0)
            emu.inject(fault)

        threading.Thread(target=inject_once_moving, daemon=True).start()
        target = Q0.copy()
        target[0] += 1.2
        out = {"reason": None, "message": ""}
        try:
            backend(np.stack([Q0, target])[None], np.array([2]), None, None)
        except HardwareFault as err:
            out = {"reason": err.reason, "message": str(err)}
        time.sleep(0.5)  # braking to rest
        q_before = np.asarray(emu.snapshot()["q"])
        time.sleep(0.3)
        out["moved_after_s"] = float(np.max(np.abs(np.asarray(emu.snapshot()["q"]) - q_before)))
        backend.close()
    samples, events = read_log(backend.log_dir)
    out.update(t=samples["t"].tolist(), q_finite=bool(np.all(np.isfinite(samples["q"]))),
               missed=backend.missed, dt=backend.observer.dt, events=[e["kind"] for e in events],
               fault_t=events[-1]["t"], fault_reason=events[-1].get("reason"))
    return out


if __name__ == "__main__":
    print(json.dumps(main(sys.argv[1], sys.argv[2])), flush=True)
