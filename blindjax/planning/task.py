"""What the planner knows of a batch of scenes: the `Task` every planning call starts from."""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from blindjax.world import distance_field


@struct.dataclass(frozen=True)
class Task:
    """What the planner knows of B scenes (B leading on every array; the grid is shared).

    known_dist: (B, X, Y, Z) distance fields of the known occupancy (the cabinet's walls);
    unknown: (X, Y, Z) bool mask of the unknown region; q_start / q_goal: (B, 6). What the
    unknown region holds reaches only the execution backend, through its own world handle.
    """

    known_dist: jax.Array
    unknown: jax.Array
    q_start: jax.Array
    q_goal: jax.Array


_distance_fields = jax.jit(jax.vmap(distance_field, in_axes=(None, 0)))


def task_of(scenes, full_knowledge: bool = False) -> Task:
    """The Task of a batch of `blindjax.world.scenes.Scenes`: the distance fields of its known
    occupancy (computed on the device), its unknown region, start and goal.

    full_knowledge: take the true occupancy as known (the solvability filter's question: is
    there a path in G when every obstacle is known?).
    """
    occ = scenes.occupancy if full_knowledge else scenes.known_occupancy
    return Task(known_dist=_distance_fields(scenes.grid, jnp.asarray(occ)),
                unknown=jnp.asarray(scenes.unknown_mask()),
                q_start=jnp.asarray(scenes.q_start, jnp.float32),
                q_goal=jnp.asarray(scenes.q_goal, jnp.float32))


__all__ = ["Task", "task_of"]
