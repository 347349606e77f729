"""`contact=oracle`: the paper's simulated contact estimate.

The true contact point plus N(0, σ²) per axis, projected to the nearest of the robot's surface
samples at q_col (paper, Sec. V: σ = 3 cm). It reads `Execution.truth`, so it exists only in
simulation; on a real arm the particle filter takes its place. The first colliding link comes
from the truth as well, as in the paper's simulation.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

import blindjax.robot as robot_lib
from blindjax.contracts import ContactEstimate, Execution
from blindjax.errors import config_error


@dataclasses.dataclass(frozen=True)
class OracleConfig:
    """noise_m: std per axis (m) of the estimate around the true point (paper: 0.03)."""

    noise_m: float = 0.03

    def __post_init__(self):
        if not self.noise_m >= 0:
            raise config_error("noise_m", self.noise_m, ">= 0")


class OracleLocalizer:
    name = "oracle"

    def __init__(self, grid, robot: robot_lib.Robot, config: OracleConfig = OracleConfig()):
        self.robot, self.config = robot, config

        def one(ex: Execution, key) -> ContactEstimate:
            pts, normals = robot_lib.surface_points(robot, ex.q_col)  # (P, 3)
            noisy = ex.truth.contact_point + config.noise_m * jax.random.normal(key, (3,))
            i = jnp.argmin(jnp.sum(jnp.square(pts - noisy), axis=-1))
            return ContactEstimate(point=pts[i], link=robot.surface_link[i].astype(jnp.int32),
                                   normal=normals[i], first_link=ex.truth.first_link,
                                   valid=ex.contact)

        self._localize = jax.jit(jax.vmap(one))

    def __call__(self, execution: Execution, known_free, keys) -> ContactEstimate:
        del known_free  # the oracle knows where the contact is
        return self._localize(execution, keys)
