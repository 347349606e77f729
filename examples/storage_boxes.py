"""A scene domain written outside blindjax, in one file: the sink cabinet's valve behind 2-6
storage boxes (README "Bring your own domain"). Every entry point takes it by configuration:

    python -m experiments.show_scenes ...            (see the README for the whole walk-through)
    python -m experiments.gen_data domain=examples.storage_boxes:DOMAIN n=2000
    python -m experiments.run domain=examples.storage_boxes:DOMAIN domain.max_boxes=4

A domain is a `blindjax.world.scenes.Domain`: the cabinet and its walls, a `layout` (the target
and the witness path's waypoints; here the pipes domain's valve layout) and a `populate` that
places the obstacles clear of the witness path, with a frozen settings dataclass whose fields
become the `domain.*` knobs of every entry point.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from blindjax.world.scenes import common, pipes
from blindjax.world.scenes.settings import CorridorConfig, at_least, ordered

CAB = common.CABINET
(_X0, _Y0, _Z0), (_X1, _Y1, _Z1) = CAB.faces


@dataclasses.dataclass(frozen=True)
class StorageBoxesConfig(CorridorConfig):
    """min_boxes, max_boxes: boxes per scene; box_half_min, box_half_max: half extents (m);
    box_gap: metres a box keeps from the valve and the other boxes; box_candidates: boxes
    drawn per scene (the first that fit are taken)."""

    min_boxes: int = 2
    max_boxes: int = 6
    box_half_min: float = 0.04
    box_half_max: float = 0.10
    box_gap: float = 0.01
    box_candidates: int = 48

    def __post_init__(self):
        super().__post_init__()
        at_least(self, "min_boxes", 0)
        ordered(self, "min_boxes", "max_boxes")
        at_least(self, "box_half_min", 0.01)
        ordered(self, "box_half_min", "box_half_max")
        at_least(self, "box_gap", 0.0)
        at_least(self, "box_candidates", 1)

    @property
    def n_variable(self) -> int:
        return self.max_boxes + 2          # the boxes, the valve's stub and wheel


def populate(key, layout, spheres, config: StorageBoxesConfig):
    k = config.box_candidates
    kh, kc, kn = jax.random.split(key, 3)
    half = jax.random.uniform(kh, (k, 3), minval=config.box_half_min, maxval=config.box_half_max)
    lo, hi = jnp.array([_X0, _Y0, _Z0]) + half, jnp.array([_X1, _Y1, _Z1]) - half
    centre = lo + jax.random.uniform(kc, (k, 3)) * jnp.maximum(hi - lo, 0.0)
    cands = common.boxes(centre, jnp.eye(3), half)
    ok = common.clearance(cands, spheres) > config.clearance
    n = jax.random.randint(kn, (), config.min_boxes, config.max_boxes + 1)
    target = layout["target_prims"]
    boxes, labels, counts = common.select(
        cands, jnp.full((k,), common.BOX_OBJECT, jnp.int32), ok, jnp.zeros(k, jnp.int32),
        n[None], config.max_boxes, fixed=target, gap_fixed=config.box_gap,
        gap_accepted=config.box_gap)
    label = jnp.concatenate([labels, jnp.full((target.n,), common.VALVE, jnp.int32)])
    return common.cat(boxes, target), label, counts[0] == n


_walls, _wall_labels = common.cabinet_walls(CAB, face_frame=True, counter=True)

DOMAIN = common.Domain(
    name="storage_boxes", description="valve under a sink cabinet behind 2-6 storage boxes",
    cabinet=CAB, walls=_walls, wall_labels=_wall_labels, layout=pipes.layout, populate=populate,
    config_class=StorageBoxesConfig,
    presets={"small": StorageBoxesConfig(max_boxes=3, box_half_max=0.07)})
