"""The UR10e hardware backend (`backend=rtde`, through ur-rtde), its offline replay
(`backend=replay`) and the loopback controller emulator that dry-runs them.

    emu = EmulatorProcess(EmulatorConfig(host=free_loopback_host()), boxes=scene.emulator_boxes())
    backend = RTDEBackend(grid, robot, RTDEConfig(host=emu.config.host))  # BACKENDS.make("rtde", ...)
    backend.connect(scene.tool)                                         # the pre-flight

Modules: `caps` (the hard caps), `config` (settings), `preflight`, `limits` (the path check),
`rtde_link` (ur-rtde: samples, moves, the controller's watchdog, the stop), `rtde_backend`,
`stop_signals` (SIGINT/SIGTERM as exceptions), `faults`, `signal_log` (`read_log`), `replay`,
`scene` (scene files), `emulator` (a package: the controller emulator), `protocol`,
`control_script`. ur-rtde is imported only when a backend connects; install it with
`pip install 'blindjax[hardware]'`.
"""

from blindjax.hardware.config import ReplayConfig, RTDEConfig
from blindjax.hardware.faults import (
    FAULT_REASONS,
    HARDWARE_FAILURES,
    HardwareFault,
    Interrupted,
    PathRefused,
    PreflightRefused,
)
from blindjax.hardware.replay import ReplayBackend
from blindjax.hardware.rtde_backend import RTDEBackend
from blindjax.hardware.signal_log import SignalLog, read_log

__all__ = ["FAULT_REASONS", "HARDWARE_FAILURES", "HardwareFault", "Interrupted", "PathRefused",
           "PreflightRefused", "RTDEBackend", "RTDEConfig", "ReplayBackend", "ReplayConfig",
           "SignalLog", "read_log"]
