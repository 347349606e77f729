"""CMAX (Vemula et al.): inflate the cost of state-action pairs near observed discrepancies.

Every contact records its (vertex, action) pair; that edge is then infinite, and an edge of the
same action within cmax_delta of a recorded vertex costs cmax_penalty · s / d more per unit of
distance (`cmax_cost: inverse`, the paper; s the finest lattice step in the metric's unit) or
cmax_penalty (`flat`, the CMAX code's). With a (learned) predictor, beta c_W biases the cost
too ("CMAX + CNN/Diffusion").
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax.errors import config_error
from blindjax.planning.costs import (
    ContactRecord,
    CostConfig,
    CostData,
    EdgeBatch,
    LatticePlanner,
    OccupancyUse,
    add_invalid_edge,
    attempted,
    check_nonnegative,
)
from blindjax.world import lever_arms

CMAX_METRICS = ("euclidean", "lever", "cells")
CMAX_COSTS = ("inverse", "flat")


@dataclasses.dataclass(frozen=True)
class CMAXConfig(CostConfig):
    """beta: weight of c_W, only with an informative (learned) predictor.
    cmax_delta: CMAX's neighbourhood of a discrepancy, in radians of joint-space distance
      (`cmax_metric`). The CMAX authors' δ = 3 cells of a tenth of each joint's range is about
      0.5-0.85 rad on the shoulder and elbow; 3 cells of our fine lattice would be 0.06 rad.
    cmax_metric: the joint-space distance d: `euclidean` (||Δq||, rad), `lever` (each joint
      weighted by its lever arm over the largest one: rad at the longest arm), or `cells`
      (lattice cells, the reference code's unit; cmax_delta is then in cells).
    cmax_cost: `inverse` (the paper: cmax_penalty · s / d, s the finest lattice step in the
      metric's unit, so one step away costs cmax_penalty per unit distance) or `flat` (the
      CMAX code's inflated cost: cmax_penalty anywhere within δ).
    cmax_penalty: CMAX inflated cost per unit distance (CMAX++ uses 100; 1e6 swamps float32).
    """

    beta: float = 1.0
    cmax_delta: float = 0.3
    cmax_metric: str = "euclidean"
    cmax_cost: str = "inverse"
    cmax_penalty: float = 100.0

    def __post_init__(self):
        super().__post_init__()
        check_nonnegative(self, "beta", "cmax_delta", "cmax_penalty")
        if self.cmax_metric not in CMAX_METRICS:
            raise config_error("cmax_metric", self.cmax_metric, f"one of {', '.join(CMAX_METRICS)}")
        if self.cmax_cost not in CMAX_COSTS:
            raise config_error("cmax_cost", self.cmax_cost, f"one of {', '.join(CMAX_COSTS)}")


def cmax_penalty(z_from, action, invalid_z, invalid_action, invalid_valid, delta, scale=None,
                 flat: bool = False):
    """max over same-action discrepancies within delta of 1/d (inf at d = 0), or 1 (flat);
    (M,). d = ||(z_from - z_invalid) * scale|| (scale (D,): the metric's unit per lattice cell;
    None = cells); the inverse penalty is normalized to min(scale) / d."""
    dz = (z_from[:, None, :] - invalid_z[None]).astype(jnp.float32)
    unit = 1.0
    if scale is not None:
        scale = jnp.asarray(scale, jnp.float32)
        dz, unit = dz * scale, jnp.min(scale)
    d = jnp.linalg.norm(dz, axis=-1)
    near = invalid_valid[None] & (invalid_action[None] == action[:, None]) & (d < delta)
    inv_d = jnp.where(d > 0, unit / jnp.maximum(d, 1e-9), jnp.inf)
    if flat:
        inv_d = jnp.where(d > 0, 1.0, jnp.inf)
    return jnp.max(jnp.where(near, inv_d, 0.0), axis=-1, initial=0.0)


def cmax_scale(robot: robot_lib.Robot, resolution, metric: str):
    """(D,) the CMAX metric's unit per lattice cell of each joint (None for `cells`)."""
    if metric == "cells":
        return None
    res = np.asarray(resolution, np.float64)
    if metric == "lever":
        arm = lever_arms(robot).max(axis=1)
        res = res * arm / arm.max()
    return res


class CMAX(LatticePlanner):
    """`planner=cmax`."""

    name = "cmax"

    def __init__(self, grid, robot, config: CMAXConfig = CMAXConfig()):
        super().__init__(grid, robot, config)

    def occupancy(self, with_predictor: bool) -> OccupancyUse | None:
        return OccupancyUse(self.config.beta) if with_predictor and self.config.beta > 0 else None

    def check_resolution(self, resolution) -> None:
        if self.config.cmax_metric != "cells" and resolution is None:
            raise ValueError(f"CMAX with cmax_metric={self.config.cmax_metric!r} needs the "
                             "lattice resolution: make_edge_cost(..., resolution=...)")

    def edge_terms(self, batch: EdgeBatch, resolution):
        cfg, data = self.config, batch.data
        scale = cmax_scale(self.robot, resolution, cfg.cmax_metric)
        pen = cmax_penalty(batch.z_abs, batch.action, data.invalid_z, data.invalid_action,
                           data.invalid_valid, cfg.cmax_delta, scale, cfg.cmax_cost == "flat")
        penalty = cfg.cmax_penalty * jnp.where(jnp.isinf(pen), 0.0, pen)
        return penalty, attempted(batch)

    def fold_contact(self, data: CostData, record: ContactRecord) -> CostData:
        return jax.lax.cond(
            record.observed,
            lambda d: add_invalid_edge(d, record.invalid_slot, record.z_abs, record.action),
            lambda d: d, data)


__all__ = ["CMAX", "CMAXConfig", "CMAX_COSTS", "CMAX_METRICS", "cmax_penalty", "cmax_scale"]
