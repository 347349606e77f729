"""The partial occupancy map Ŵ is built from (paper, "Occupancy Estimation Module"): voxels
swept without collision are free, voxels at estimated contact locations are occupied, the rest
is unknown. The loop and the predictors' training data both fold each execution into it with
`update_map`, so a predictor is trained on the maps it will be given.

Contact marks (`contact_marks`, rule `contact_mark`):
  estimate (default): of the voxels the colliding configuration q_col newly entered (the
    robot's voxels there that are unknown and not known free; at least one of them is
    occupied, CHS's argument), those within radius_m of the estimated point, and always the
    nearest one. The estimate lies on the robot's surface, in space the motion certified free
    before it stopped, so the paper's "voxels at estimated contact locations" is read on the
    obstacle's side of that surface.
  snapped: the nearest of those voxels alone.
  point: the voxel holding the estimate (and any within radius_m): the paper's words taken
    literally. Free wins in `partial_map`, so most of these marks are erased (issue 23: 1 of 44
    training samples that touched an object kept one; `tests/test_loop.py` measures it).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

import blindjax.robot as robot_lib
from blindjax.contracts import ContactEstimate, Execution
from blindjax.errors import config_error
from blindjax.world import VoxelGrid, link_voxels

CONTACT_MARKS = ("estimate", "snapped", "point")
CONTACT_MARK = "estimate"
CONTACT_MARK_RADIUS_M = 0.03
"""The default radius: the paper's σ of the simulated estimate (3 cm per axis)."""


def check_mark(rule: str, radius_m: float) -> None:
    """ConfigError naming contact_mark or contact_mark_radius_m when either is invalid."""
    if rule not in CONTACT_MARKS:
        raise config_error("contact_mark", rule, f"one of {', '.join(CONTACT_MARKS)}")
    if not (radius_m >= 0 and math.isfinite(radius_m)):
        raise config_error("contact_mark_radius_m", radius_m, ">= 0")


def partial_map(free, contact, unknown):
    """Ŵ before prediction: 0.5 unknown, 0 known-free, 1 at estimated contacts (unknown region;
    0 elsewhere, where the world is known). A voxel swept free after a contact was marked in it
    is free: a completed sweep is certain, a contact estimate is not."""
    w = jnp.where(contact, 1.0, 0.5)
    w = jnp.where(free, 0.0, w)
    return jnp.where(unknown, w, 0.0).astype(jnp.float32)


def estimate_voxels(grid: VoxelGrid, point, radius_m: float) -> jax.Array:
    """bool (X, Y, Z): the voxels whose centres lie within radius_m of the point, and always the
    voxel that holds it (nothing when the point is outside the grid); `contact_mark: point`."""
    idx = grid.world_to_index(point)
    flat = grid.flat_index(idx)
    own = (jnp.arange(grid.size) == flat).reshape(grid.shape)
    if radius_m <= 0:
        return own
    d2 = jnp.sum(jnp.square(grid.centers() - point), axis=-1)
    return own | (d2 <= radius_m * radius_m)


def contact_marks(grid: VoxelGrid, robot: robot_lib.Robot, rule: str, radius_m: float, q_col,
                  point, region) -> jax.Array:
    """bool (X, Y, Z): the voxels one contact estimate marks occupied (module docstring).

    q_col (D,): where the contact was detected; point (3,): the estimated contact point;
    region: where the obstacle can be, the voxels unknown and not known free (the execution's
    own sweep included). Marks never leave `region` except under `point`.
    """
    check_mark(rule, radius_m)
    if rule == "point":
        return estimate_voxels(grid, point, radius_m)
    entered = link_voxels(grid, robot, q_col) & region
    d2 = jnp.sum(jnp.square(grid.centers() - point), axis=-1)
    nearest = jnp.argmin(jnp.where(entered, d2, jnp.inf).reshape(-1))
    marks = (jnp.arange(grid.size) == nearest).reshape(grid.shape) & jnp.any(entered)
    if rule == "estimate" and radius_m > 0:
        marks |= entered & (d2 <= radius_m * radius_m)
    return marks


def update_map(grid: VoxelGrid, robot: robot_lib.Robot, rule: str, radius_m: float, free,
               contact, execution: Execution, estimate: ContactEstimate, unknown, active=True):
    """One scene's (free, contact, left_mark) after one execution: the voxels its completed
    edges certified free (inside `unknown`) join `free`; a contact of an `active` scene with a
    valid estimate marks voxels (`contact_marks` under `rule`) in `contact`; left_mark: some
    mark landed on a voxel that is unknown and not known free. Pure; vmap it over scenes."""
    free = free | (execution.free & unknown)
    observed = execution.contact & active & estimate.valid
    marks = observed & contact_marks(grid, robot, rule, radius_m, execution.q_col, estimate.point,
                                     unknown & ~free)
    left_mark = jnp.any(marks & unknown & ~free)
    return free, (contact | marks) & unknown, left_mark


__all__ = ["CONTACT_MARK", "CONTACT_MARKS", "CONTACT_MARK_RADIUS_M", "check_mark",
           "contact_marks", "estimate_voxels", "partial_map", "update_map"]
