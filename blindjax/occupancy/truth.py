"""`predictor=truth`: the scene's true occupancy of the unknown region, a bound for diagnosis.

The one predictor that reads the truth. It answers "how much could a perfect predictor help the
planners?", so it is never a method: the tables render its rows apart, as bounds, and
`experiment=table1` refuses it unless it is named. The loop hands it the truth only because it
declares `needs_truth` (`blindjax.loop.Loop.run`'s `truth=`); every other stage sees what a robot
observes.

Two modes (`TruthConfig.mode`):
- `interacted`: the objects the robot has touched so far: what the learned models are trained
  to predict (`blindjax.training_data`: the voxels of every primitive touched, the rest free).
  A contact touches the primitive nearest to its true contact point (signed distance), as in
  the training data.
- `all`: every object of the scene (everything but the known structure).

An object's voxels are those whose centre lies within half a voxel of it: the rule of
`world.rasterize` and of the training targets.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from flax import struct

from blindjax.errors import config_error
from blindjax.world import Primitives, region_slices, signed_distance
from blindjax.world.scenes import ROLE, get_domain
from blindjax.world.scenes.common import STRUCTURE

TRUTH_MODES = ("interacted", "all")


@dataclasses.dataclass(frozen=True)
class TruthConfig:
    """mode: `interacted` (the objects touched so far) or `all` (every object)."""

    mode: str = "interacted"

    def __post_init__(self):
        if self.mode not in TRUTH_MODES:
            raise config_error("mode", self.mode, f"one of {', '.join(TRUTH_MODES)}")


@struct.dataclass(frozen=True)
class TruthState:
    """What the bound knows of B scenes (B leading).

    objects: (B, N, X', Y', Z') bool, each primitive's voxels in the unknown region.
    primitives: the scenes' Primitives (B, N), for the nearest primitive to a contact.
    obstacle: (B, N) bool, primitives that are not known structure.
    touched: (B, N) bool, obstacle primitives touched so far.
    """

    objects: jax.Array
    primitives: Primitives
    obstacle: jax.Array
    touched: jax.Array


class TruthPredictor:
    """`predictor=truth` (module docstring). Its name carries the mode ("truth-interacted"),
    which the trial rows record, so that the two bounds never pool."""

    informative = True  # a perfect estimate: CHS and CMAX apply their beta to it
    needs_truth = True

    def __init__(self, domain: str, config: TruthConfig = TruthConfig()):
        self.config = config
        self.name = f"truth-{config.mode}"
        dom = get_domain(domain)
        self.grid = dom.grid()
        self.offset, self.shape = tuple(dom.cabinet.unknown_offset), tuple(dom.cabinet.unknown_shape)
        self._objects = jax.jit(jax.vmap(self._objects_one))
        self._observe = jax.jit(jax.vmap(self._observe_one))

    def _centers(self):
        return self.grid.centers()[region_slices(self.offset, self.shape)]

    def _objects_one(self, prims: Primitives):
        sd = signed_distance(prims, self._centers())  # (X', Y', Z', N)
        return jnp.moveaxis(sd <= 0.5 * self.grid.voxel_size, -1, 0)

    def truth_of(self, scenes) -> TruthState:
        """The state of a batch of `Scenes` before any contact (nothing touched)."""
        if (tuple(scenes.unknown_offset), tuple(scenes.unknown_shape)) != (self.offset, self.shape):
            raise ValueError(f"predictor {self.name!r} was built for an unknown region of shape "
                             f"{self.shape} at {self.offset}, the scenes have {tuple(scenes.unknown_shape)} at "
                             f"{tuple(scenes.unknown_offset)}")
        obstacle = jnp.asarray(ROLE)[scenes.label] != STRUCTURE
        obstacle = obstacle & scenes.primitives.valid
        return TruthState(objects=self._objects(scenes.primitives), primitives=scenes.primitives,
                          obstacle=obstacle, touched=jnp.zeros(obstacle.shape, bool))

    def _observe_one(self, touched, prims, obstacle, contact, point):
        nearest = jnp.argmin(signed_distance(prims, point))
        hit = contact & (jnp.arange(touched.shape[0]) == nearest) & obstacle
        return touched | hit

    def observe(self, state: TruthState, contact, contact_point) -> TruthState:
        """The state after executions whose stop was a contact (`contact` (B,) bool) at the true
        points `contact_point` (B, 3) (`Execution.truth.contact_point`)."""
        touched = self._observe(state.touched, state.primitives, state.obstacle,
                                jnp.asarray(contact, bool), contact_point)
        return state.replace(touched=touched)

    def __call__(self, partial_maps, keys, truth: TruthState):
        """The true occupancy (B, X', Y', Z') float32 of the touched objects (or all)."""
        del keys
        if tuple(partial_maps.shape[1:]) != self.shape:
            raise ValueError(f"predictor {self.name!r} predicts the unknown region {self.shape}, "
                             f"got partial maps of shape {tuple(partial_maps.shape[1:])}")
        use = truth.obstacle if self.config.mode == "all" else truth.touched
        occupied = jnp.any(truth.objects & use[:, :, None, None, None], axis=1)
        return occupied.astype(jnp.float32)


__all__ = ["TRUTH_MODES", "TruthConfig", "TruthPredictor", "TruthState"]
