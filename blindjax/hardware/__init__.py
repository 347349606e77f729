"""The UR10e hardware backend (`backend=rtde`, through ur-rtde), its offline replay
(`backend=replay`) and the loopback controller emulator that dry-runs them.

    emu = EmulatorProcess(EmulatorConfig(host=free_loopback_host()), boxes=scene.emulator_boxes())
    backend = RTDEBackend(grid, robot, RTDEConfig(host=emu.config.host))  # BACKENDS.make("rtde", ...)

The backend modules import ur-rtde only when they connect; install it with
`pip install 'blindjax[hardware]'`.
"""

from blindjax.hardware.config import ReplayConfig, RTDEConfig
from blindjax.hardware.replay import ReplayBackend
from blindjax.hardware.rtde_backend import RTDEBackend
from blindjax.hardware.signal_log import SignalLog, read_log

__all__ = ["RTDEBackend", "RTDEConfig", "ReplayBackend", "ReplayConfig", "SignalLog", "read_log"]
