"""The UR10e plus a scene's obstacles as one `mjx.Model` per domain with fixed geom slots.

MJX picks its collision functions by geom type when it traces, so the model holds a fixed
number of obstacle slots per type (`SlotCounts`: boxes, capsules, cylinders); a scene fills the
slots of each primitive's kind with its pose and size (`scene_geoms`), the rest stay parked
far out of reach, and `with_scene` writes one scene's slots into the model's arrays, so one jit
serves every scene. Obstacles collide only with the robot (contype/conaffinity from
`robot.mjcf`: no obstacle–obstacle pairs, so MJX's missing cylinder–box function is never
needed; the robot's capsules collide with all three kinds) and robot self-collisions are off.
The static base (link 0) is excluded: it never leaves the origin and sits 0.7 m above the floor.

What the MJX scene models differently from the voxel scene: exact capsules, boxes and
cylinders (the voxel scene marks every 2 cm voxel whose centre lies within 1 cm of one) and
the robot's capsules (the voxel robot is the capsules' covering spheres, 8 mm larger, tested
against voxels with the swept-volume margin).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from flax import struct

from blindjax.errors import config_error
from blindjax.robot.dynamics import scaled_arm
from blindjax.sim.mjx_import import mjx
from blindjax.world.primitives import BOX, CAPSULE, CYLINDER, KIND_NAMES

PARK = 50.0  # m: unused slots sit here (the arm reaches 1.3 m)
_MJ_TYPE = {BOX: "box", CAPSULE: "capsule", CYLINDER: "cylinder"}
KINDS = (BOX, CAPSULE, CYLINDER)


@dataclasses.dataclass(frozen=True)
class SlotCounts:
    """Obstacle slots per geom kind (walls included): box, capsule, cylinder."""

    box: int = 28
    capsule: int = 16
    cylinder: int = 12

    def __post_init__(self):
        for name in ("box", "capsule", "cylinder"):
            if not getattr(self, name) >= 0:
                raise config_error(name, getattr(self, name), ">= 0")

    def of(self, kind: int) -> int:
        return {BOX: self.box, CAPSULE: self.capsule, CYLINDER: self.cylinder}[kind]


def _slot_xml(slots: SlotCounts) -> str:
    lines = []
    for kind in KINDS:
        for i in range(slots.of(kind)):
            size = "0.01 0.01 0.01" if kind == BOX else "0.01 0.01"
            lines.append(f'    <geom name="slot_{KIND_NAMES[kind]}{i}" class="world" '
                         f'type="{_MJ_TYPE[kind]}" pos="{PARK} {PARK} {PARK}" size="{size}"/>')
    return "\n".join(lines)


@struct.dataclass(frozen=True)
class SceneLayout:
    """Where things sit in the scene model: slot_ids (G,) int32 geom ids of the obstacle slots
    (boxes, then capsules, then cylinders); slot_kind (G,) int32; geom_link (ngeom,) int32 the
    robot link of each geom (-1 for obstacles)."""

    slot_ids: jax.Array
    slot_kind: jax.Array
    geom_link: jax.Array


def scene_mjmodel(robot, slots: SlotCounts, *, mass_scale=1.0, inertia_scale=1.0,
                  timestep: float = 0.002, solver_iterations: int = 8,
                  max_geom_pairs: int = -1) -> tuple[mujoco.MjModel, SceneLayout]:
    """The arm (masses / inertias scaled per link: the simulated arm's model error) plus the
    parked obstacle slots. max_geom_pairs > 0: MJX's broad phase keeps only that many
    closest pairs (by bounding sphere) per collision function."""
    xml_world = _slot_xml(slots)
    top = (f'<custom><numeric name="max_geom_pairs" data="{int(max_geom_pairs)}"/></custom>'
           if max_geom_pairs > 0 else "")
    mj = scaled_arm(robot, mass_scale=mass_scale, inertia_scale=inertia_scale,
                    timestep=timestep, world_xml=xml_world, top_xml=top)
    mj.opt.iterations = solver_iterations
    mj.opt.ls_iterations = solver_iterations
    base_body = mj.body("base").id
    link = np.full(mj.ngeom, -1, np.int32)
    for g in range(mj.ngeom):
        b = mj.geom_bodyid[g]
        if b == base_body:
            mj.geom_contype[g] = mj.geom_conaffinity[g] = 0
        elif b > base_body:
            link[g] = b - base_body
    ids, kinds = [], []
    for kind in KINDS:
        for i in range(slots.of(kind)):
            ids.append(mj.geom(f"slot_{KIND_NAMES[kind]}{i}").id)
            kinds.append(kind)
    layout = SceneLayout(slot_ids=jnp.asarray(ids, jnp.int32), slot_kind=jnp.asarray(kinds, jnp.int32),
                         geom_link=jnp.asarray(link))
    return mj, layout


@struct.dataclass(frozen=True)
class SceneGeoms:
    """One scene's slot values (a batch adds B): pos (G, 3), quat (G, 4) (w, x, y, z), size
    (G, 3) MuJoCo sizes, rbound (G,) bounding-sphere radii."""

    pos: jax.Array
    quat: jax.Array
    size: jax.Array
    rbound: jax.Array


def quat_of(rot: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations -> (..., 4) unit quaternions (w, x, y, z) (MuJoCo's convention)."""
    rot = np.asarray(rot, np.float64)
    out = np.zeros(rot.shape[:-2] + (4,))
    flat, res = rot.reshape(-1, 3, 3), out.reshape(-1, 4)
    for n, m in enumerate(flat):
        mujoco.mju_mat2Quat(res[n], m.reshape(-1))
    return out


def scene_geoms(primitives, slots: SlotCounts, domain: str = "") -> SceneGeoms:
    """Batched `Primitives` (B, N) -> `SceneGeoms` (B, G): each valid primitive fills the next
    slot of its kind. Raises ValueError naming the counts when a scene does not fit."""
    kind = np.asarray(primitives.kind)
    valid = np.asarray(primitives.valid)
    pose = np.asarray(primitives.pose, np.float64)
    size = np.asarray(primitives.size, np.float64)
    if kind.ndim == 1:
        kind, valid, pose, size = kind[None], valid[None], pose[None], size[None]
    b = kind.shape[0]
    total = sum(slots.of(k) for k in KINDS)
    pos = np.full((b, total, 3), PARK)
    quat = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (b, total, 1))
    gsize = np.full((b, total, 3), 0.01)
    rbound = np.full((b, total), 0.02)
    for i in range(b):
        start = 0
        for k in KINDS:
            mine = np.flatnonzero(valid[i] & (kind[i] == k))
            if len(mine) > slots.of(k):
                counts = {KIND_NAMES[c]: int(np.sum(valid[i] & (kind[i] == c))) for c in KINDS}
                raise ValueError(
                    f"scene {i}{' of ' + domain if domain else ''} has {len(mine)} "
                    f"{KIND_NAMES[k]} geoms but the MJX model has {slots.of(k)} {KIND_NAMES[k]} "
                    f"slots (scene counts {counts}; slots {dataclasses.asdict(slots)}): raise "
                    f"backend.{KIND_NAMES[k]}_slots")
            sl = slice(start, start + len(mine))
            pos[i, sl] = pose[i, mine, :3, 3]
            quat[i, sl] = quat_of(pose[i, mine, :3, :3])
            s = size[i, mine]
            gsize[i, sl] = s
            if k == BOX:
                rbound[i, sl] = np.linalg.norm(s, axis=-1)
            elif k == CAPSULE:
                rbound[i, sl] = s[:, 0] + s[:, 1]
            else:
                rbound[i, sl] = np.hypot(s[:, 0], s[:, 1])
            start += slots.of(k)
    f32 = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return SceneGeoms(pos=f32(pos), quat=f32(quat), size=f32(gsize), rbound=f32(rbound))


def with_scene(model: mjx.Model, layout: SceneLayout, geoms: SceneGeoms) -> mjx.Model:
    """The model with one scene's slot poses and sizes written in (traceable; vmap over
    geoms)."""
    ids = layout.slot_ids
    return model.replace(
        geom_pos=model.geom_pos.at[ids].set(geoms.pos),
        geom_quat=model.geom_quat.at[ids].set(geoms.quat),
        geom_size=model.geom_size.at[ids].set(geoms.size),
        geom_rbound=model.geom_rbound.at[ids].set(geoms.rbound))


@struct.dataclass(frozen=True)
class RobotContact:
    """The deepest robot–obstacle contact of one state: touching bool (some penetration
    dist < 0); point (3,) its position (MJX's midpoint between the surfaces: within half the
    penetration of the robot's surface); link int32 its robot link; first_link int32 the most
    proximal link in contact (99 without contact); depth: its penetration (m, ≥ 0)."""

    touching: jax.Array
    point: jax.Array
    link: jax.Array
    first_link: jax.Array
    depth: jax.Array


def robot_contact(layout: SceneLayout, data: mjx.Data) -> RobotContact:
    """What MJX's contact list says about the robot touching an obstacle."""
    con = data._impl.contact
    g = con.geom
    link = jnp.maximum(layout.geom_link[g[:, 0]], layout.geom_link[g[:, 1]])
    hit = (con.dist < 0.0) & (link >= 1)
    i = jnp.argmin(jnp.where(hit, con.dist, jnp.inf))
    touching = jnp.any(hit)
    return RobotContact(
        touching=touching, point=con.pos[i],
        link=jnp.where(touching, link[i], 99).astype(jnp.int32),
        first_link=jnp.min(jnp.where(hit, link, 99)).astype(jnp.int32),
        depth=jnp.where(touching, -con.dist[i], 0.0))


__all__ = ["PARK", "RobotContact", "SceneGeoms", "SceneLayout", "SlotCounts", "quat_of",
           "robot_contact", "scene_geoms", "scene_mjmodel", "with_scene"]
