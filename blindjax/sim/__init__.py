"""Execution backends: the execution record, its protocol, and the registry of backends.

    backend = sim.make_backend("geometric", grid, robot)      # or a GeometricConfig
    ex = backend(paths, n_vertices, backend.world_of(scenes), keys)
"""

from blindjax.registry import Registry
from blindjax.sim.execution import Execution, ExecutionTruth, Executor, JointSignals
from blindjax.sim.geometric import GeometricBackend, GeometricConfig, GeometricWorld
from blindjax.sim.mjx import MjxBackend, MjxConfig, MjxWorld

BACKENDS = Registry("backend")
BACKENDS.register("geometric", GeometricBackend, GeometricConfig,
                  "swept-volume test against the true occupancy (the paper's simulation)")
BACKENDS.register("mjx", MjxBackend, MjxConfig,
                  "MJX physics: torque controller, sensor noise, model error, momentum observer")


def _rtde(grid, robot, config):
    from blindjax.hardware.rtde_backend import RTDEBackend  # ur-rtde only where it is used

    return RTDEBackend(grid, robot, config)


def _replay(grid, robot, config):
    from blindjax.hardware.replay import ReplayBackend

    return ReplayBackend(grid, robot, config)


from blindjax.hardware.config import ReplayConfig, RTDEConfig  # noqa: E402 (after sim's own modules)

BACKENDS.register("rtde", _rtde, RTDEConfig, "a real UR10e (or the emulator) through ur-rtde, one scene")
BACKENDS.register("replay", _replay, ReplayConfig, "an rtde trial's signal log re-run offline")


def make_backend(name: str, grid, robot, config=None) -> Executor:
    """The registered backend `name` for this grid and robot (config: its settings
    dataclass; None = the defaults)."""
    entry = BACKENDS.get(name)
    return entry.factory(grid, robot, entry.config() if config is None else config)


__all__ = ["BACKENDS", "Execution", "ExecutionTruth", "Executor", "GeometricBackend",
           "GeometricConfig", "GeometricWorld", "JointSignals", "MjxBackend", "MjxConfig", "MjxWorld",
           "make_backend"]
