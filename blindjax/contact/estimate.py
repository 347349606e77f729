"""The contact estimate the loop reads, and the localizer protocol that produces it."""

from __future__ import annotations

from typing import Protocol

import jax
from flax import struct

from blindjax.sim.execution import Execution


@struct.dataclass(frozen=True)
class ContactEstimate:
    """Where a contact is believed to be (a batch adds a leading axis B).

    point: (3,) estimated contact point on the robot's surface (world frame). link: int32
    link of that point. normal: (3,) outward surface normal there. first_link: int32 the most
    proximal link believed in contact (CHS hypotheses span first_link .. 6). valid: bool,
    an estimate exists (False where the execution had no contact).
    """

    point: jax.Array
    link: jax.Array
    normal: jax.Array
    first_link: jax.Array
    valid: jax.Array


class Localizer(Protocol):
    """Batched contact localization: B leading on every input and output."""

    name: str

    def __call__(self, execution: Execution, known_free: jax.Array,
                 keys: jax.Array) -> ContactEstimate:
        """execution: the backend's record (B, ...); known_free: (B, X, Y, Z) bool voxels
        known free before this execution; keys: (B,) PRNG keys -> ContactEstimate (B, ...)."""
