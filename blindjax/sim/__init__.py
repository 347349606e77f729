"""Execution backends: the execution record, its protocol, and the simulated backends
(`geometric`, `mjx`; the hardware ones are in `blindjax.hardware`, all registered in
`blindjax.stages`).

    backend = GeometricBackend(grid, robot)             # or BACKENDS.make("geometric", grid, robot)
    ex = backend(paths, n_vertices, backend.world_of(scenes), keys)
"""

from blindjax.contracts import Execution, ExecutionTruth, Executor, JointSignals
from blindjax.sim.geometric import GeometricBackend, GeometricConfig, GeometricWorld
from blindjax.sim.mjx import MjxBackend, MjxConfig, MjxWorld

__all__ = ["Execution", "ExecutionTruth", "Executor", "GeometricBackend", "GeometricConfig",
           "GeometricWorld", "JointSignals", "MjxBackend", "MjxConfig", "MjxWorld"]
