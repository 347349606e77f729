"""Shared pieces of the scene domains: the cabinet, primitive builders, `Scenes`, the registry.

Both domains use one cabinet frame (numbers in `CABINET`): a box open towards the robot whose
interior is exactly the unknown region, a static sub-box of the grid. Walls are 1.8 cm boards
centred on the voxel-centre planes just outside the unknown region, so each rasterizes to one
voxel layer and never spills into the unknown region.

Every primitive carries a `label` (PIPE, BOOK, ...); `ROLE[label]` groups labels into
structure (known cabinet parts), obstacles and the target.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from blindjax.robot import ur10e
from blindjax.robot.mjcf import mjcf_xml
from blindjax.world import (
    BOX,
    CAPSULE,
    CYLINDER,
    Primitives,
    VoxelGrid,
    box,
    concat,
    signed_distance,
)
from blindjax.world.grid import crop, region_slices
from blindjax.world.primitives import frame_from_z

# --------------------------------------------------------------------------------------------
# Labels

LABELS = ("wall", "frame", "counter", "floor", "pipe", "valve", "partition", "book", "box",
          "bottle", "can", "target")
(WALL, FRAME, COUNTER, FLOOR, PIPE, VALVE, PARTITION, BOOK, BOX_OBJECT, BOTTLE, CAN,
 TARGET) = range(len(LABELS))
STRUCTURE, OBSTACLE, GOAL = 0, 1, 2
ROLE = np.array([STRUCTURE, STRUCTURE, STRUCTURE, STRUCTURE, OBSTACLE, GOAL, OBSTACLE,
                 OBSTACLE, OBSTACLE, OBSTACLE, OBSTACLE, GOAL], np.int32)
"""ROLE[label]: STRUCTURE (cabinet, known), OBSTACLE (pipes, partitions, objects), GOAL."""

# --------------------------------------------------------------------------------------------
# The cabinet frame shared by the domains


@dataclasses.dataclass(frozen=True)
class Cabinet:
    """Static geometry (metres, world = robot base frame). Interior faces are `x_front`..."""

    voxel_size: float = 0.02
    grid_shape: tuple[int, int, int] = (64, 64, 48)
    grid_origin: tuple[float, float, float] = (-0.10, -0.64, -0.72)
    unknown_offset: tuple[int, int, int] = (35, 12, 6)
    unknown_shape: tuple[int, int, int] = (24, 40, 32)
    wall_half: float = 0.009          # 1.8 cm boards
    frame_width: float = 0.04         # face-frame rails and stiles (sink cabinet)
    floor_z: float = -0.70            # floor surface
    start_setback: float = 0.15       # q_start's flange sits this far in front of the opening
    goal_standoff: float = 0.09       # flange to the target's front face at q_goal

    def layer_centre(self, axis: int, index: int) -> float:
        """World coordinate of the voxel-centre plane `index` along `axis`."""
        return self.grid_origin[axis] + (index + 0.5) * self.voxel_size

    @property
    def lo(self) -> np.ndarray:
        """Interior minimum corner (the unknown region's voxel boundary)."""
        return np.asarray(self.grid_origin) + np.asarray(self.unknown_offset) * self.voxel_size

    @property
    def hi(self) -> np.ndarray:
        return self.lo + np.asarray(self.unknown_shape) * self.voxel_size

    @property
    def wall_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (3,) coordinates of the wall mid-planes just outside the interior."""
        o, s = self.unknown_offset, self.unknown_shape
        lo = np.array([self.layer_centre(a, o[a] - 1) for a in range(3)])
        hi = np.array([self.layer_centre(a, o[a] + s[a]) for a in range(3)])
        return lo, hi

    @property
    def faces(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (3,) interior faces of the walls (x_front is the face frame's back)."""
        lo, hi = self.wall_centres
        return lo + self.wall_half, hi - self.wall_half

    def grid(self) -> VoxelGrid:
        return VoxelGrid.create(self.grid_origin, self.grid_shape, self.voxel_size)


CABINET = Cabinet()


def _slab(lo, hi, label: int) -> tuple[Primitives, np.ndarray]:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return box(0.5 * (lo + hi), None, 0.5 * (hi - lo)), np.array([label], np.int32)


def cabinet_walls(cab: Cabinet = CABINET, *, face_frame: bool = True,
                  counter: bool = True) -> tuple[Primitives, np.ndarray]:
    """Known structure: back, sides, bottom, top (counter), face frame, kick panel, floor."""
    (xl, yl, zl), (xh, yh, zh) = cab.wall_centres
    t = cab.wall_half
    g0 = np.asarray(cab.grid_origin)
    g1 = g0 + np.asarray(cab.grid_shape) * cab.voxel_size
    parts = [
        _slab((xh - t, yl - t, zl - t), (xh + t, yh + t, zh + t), WALL),           # back
        _slab((xl - t, yl - t, zl - t), (xh + t, yl + t, zh + t), WALL),           # right (-y)
        _slab((xl - t, yh - t, zl - t), (xh + t, yh + t, zh + t), WALL),           # left (+y)
        _slab((xl - t, yl - t, zl - t), (xh + t, yh + t, zl + t), WALL),           # bottom
    ]
    if counter:  # two voxel layers thick, overhanging the face frame by 4 cm
        parts.append(_slab((xl - 0.05, yl - 0.05, zh - t), (xh + t, yh + 0.05, zh + t + 0.02),
                           COUNTER))
    else:
        parts.append(_slab((xl - t, yl - t, zh - t), (xh + t, yh + t, zh + t), WALL))
    if face_frame:
        w = cab.frame_width
        fx = (xl - t, xl + t)
        parts += [
            _slab((fx[0], yl - t, zh - w), (fx[1], yh + t, zh + t), FRAME),         # top rail
            _slab((fx[0], yl - t, zl - t), (fx[1], yh + t, zl + w), FRAME),         # bottom rail
            _slab((fx[0], yl - t, zl - t), (fx[1], yl + w, zh + t), FRAME),         # stile -y
            _slab((fx[0], yh - w, zl - t), (fx[1], yh + t, zh + t), FRAME),         # stile +y
        ]
    kick_x = xl + (0.05 if face_frame else 0.0)  # recessed toe kick under a sink cabinet
    parts.append(_slab((kick_x - t, yl - t, cab.floor_z), (kick_x + t, yh + t, zl - t), WALL))
    parts.append(_slab((g0[0], g0[1], cab.floor_z - 2 * t), (g1[0], g1[1], cab.floor_z), FLOOR))
    prims = concat([p for p, _ in parts])
    return prims, np.concatenate([lab for _, lab in parts])


def opening(cab: Cabinet = CABINET, face_frame: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) (3,) of the free box through which the arm enters (x = the front board)."""
    lo_c, hi_c = cab.wall_centres
    t = cab.wall_half
    w = cab.frame_width if face_frame else t
    lo = np.array([lo_c[0] - t, lo_c[1] + w, lo_c[2] + w])
    hi = np.array([lo_c[0] + t, hi_c[1] - w, hi_c[2] - w])
    return lo, hi


# --------------------------------------------------------------------------------------------
# Traceable primitive builders (the world module's constructors are host-side numpy)


def make_pose(rot: jax.Array, centre: jax.Array) -> jax.Array:
    """(..., 3, 3), (..., 3) -> (..., 4, 4)."""
    top = jnp.concatenate([rot, centre[..., :, None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], rot.dtype), top.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def segments(kind, p0, p1, radius, valid=True) -> Primitives:
    """Capsules / cylinders around p0 -> p1 (..., 3), radius (...); traceable."""
    p0, p1 = jnp.asarray(p0, jnp.float32), jnp.asarray(p1, jnp.float32)
    delta = p1 - p0
    length = jnp.linalg.norm(delta, axis=-1)
    axis = jnp.where(length[..., None] > 1e-9, delta / jnp.maximum(length, 1e-9)[..., None],
                     jnp.array([0.0, 0.0, 1.0]))
    radius = jnp.broadcast_to(jnp.asarray(radius, jnp.float32), length.shape)
    size = jnp.stack([radius, 0.5 * length, jnp.zeros_like(length)], axis=-1)
    shape = length.shape
    return Primitives(kind=jnp.broadcast_to(jnp.asarray(kind, jnp.int32), shape),
                      pose=make_pose(frame_from_z(axis), 0.5 * (p0 + p1)), size=size,
                      valid=jnp.broadcast_to(jnp.asarray(valid, bool), shape))


def boxes(centre, rot, half, valid=True) -> Primitives:
    """Oriented boxes: centre (..., 3), rot (..., 3, 3), half extents (..., 3); traceable."""
    centre = jnp.asarray(centre, jnp.float32)
    shape = centre.shape[:-1]
    rot = jnp.broadcast_to(jnp.asarray(rot, jnp.float32), shape + (3, 3))
    return Primitives(kind=jnp.full(shape, BOX, jnp.int32), pose=make_pose(rot, centre),
                      size=jnp.broadcast_to(jnp.asarray(half, jnp.float32), shape + (3,)),
                      valid=jnp.broadcast_to(jnp.asarray(valid, bool), shape))


def cat(*prims: Primitives) -> Primitives:
    """Concatenate (possibly batched, equal leading dims) Primitives along the primitive axis."""
    return Primitives(kind=jnp.concatenate([p.kind for p in prims], axis=-1),
                      pose=jnp.concatenate([p.pose for p in prims], axis=-3),
                      size=jnp.concatenate([p.size for p in prims], axis=-2),
                      valid=jnp.concatenate([p.valid for p in prims], axis=-1))


def choose(index: jax.Array, options: list) -> Any:
    """Per-element choice among pytrees with leading dims index.shape (dtype preserved)."""
    def pick(*leaves):
        out = leaves[0]
        for i, leaf in enumerate(leaves[1:], start=1):
            cond = (index == i).reshape(index.shape + (1,) * (leaf.ndim - index.ndim))
            out = jnp.where(cond, leaf, out)
        return out

    return jax.tree.map(pick, *options)


def rot_z(angle) -> jax.Array:
    c, s = jnp.cos(angle), jnp.sin(angle)
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([c, -s, z], -1), jnp.stack([s, c, z], -1),
                      jnp.stack([z, z, o], -1)], -2)


def rot_x(angle) -> jax.Array:
    c, s = jnp.cos(angle), jnp.sin(angle)
    z, o = jnp.zeros_like(c), jnp.ones_like(c)
    return jnp.stack([jnp.stack([o, z, z], -1), jnp.stack([z, c, -s], -1),
                      jnp.stack([z, s, c], -1)], -2)


def aabb(prims: Primitives) -> tuple[jax.Array, jax.Array]:
    """(..., 3) lower and upper corners of a box bounding each primitive."""
    rot = prims.pose[..., :3, :3]
    c = prims.pose[..., :3, 3]
    r, h = prims.size[..., 0:1], prims.size[..., 1:2]
    axis = jnp.abs(rot[..., :, 2])
    ext_box = jnp.einsum("...ij,...j->...i", jnp.abs(rot), prims.size, precision="highest")
    ext_capsule = axis * h + r
    ext_cylinder = axis * h + jnp.sqrt(jnp.maximum(1.0 - axis * axis, 0.0)) * r
    kind = prims.kind[..., None]
    ext = jnp.where(kind == BOX, ext_box, jnp.where(kind == CYLINDER, ext_cylinder, ext_capsule))
    return c - ext, c + ext


def raster_window(cab: Cabinet, margin: int = 3) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(lo, hi) voxel index bounds of the box that holds every variable primitive's voxels:
    the unknown region grown by `margin` voxels (pipes end inside the walls)."""
    lo = tuple(max(0, o - margin) for o in cab.unknown_offset)
    hi = tuple(min(n, o + s + margin) for o, s, n in
               zip(cab.unknown_offset, cab.unknown_shape, cab.grid_shape))
    return lo, hi


_PROBE_AXIAL = np.linspace(-1.0, 1.0, 9)
_PROBE_RING = np.array([[0, 0], [1, 0], [-1, 0], [0, 1], [0, -1]], float)
PROBE_UNITS = np.array([[a, b, z] for z in _PROBE_AXIAL for a, b in _PROBE_RING])  # (45, 3)


def probes(prims: Primitives) -> jax.Array:
    """(..., 45, 3) world points inside each primitive (for pairwise overlap tests)."""
    u = jnp.asarray(PROBE_UNITS, jnp.float32)
    size = prims.size[..., None, :]
    r, h = size[..., 0], size[..., 1]
    seg = jnp.stack([0.9 * r * u[:, 0], 0.9 * r * u[:, 1], h * u[:, 2]], axis=-1)
    bx = 0.95 * size * u
    local = jnp.where((prims.kind == BOX)[..., None, None], bx, seg)
    rot, trans = prims.pose[..., :3, :3], prims.pose[..., :3, 3]
    return jnp.einsum("...ij,...pj->...pi", rot, local, precision="highest") + trans[..., None, :]


# --------------------------------------------------------------------------------------------
# Scenes


@flax.struct.dataclass(frozen=True)
class Scenes:
    """A batch of n scenes of one domain (index i is scene i; a single scene is n = 1).

    Fields:
      grid: VoxelGrid shared by the batch (unbatched; see `vmap_axes`).
      primitives: Primitives with fields (n, N, ...): walls first, then obstacles, then the
        target; padding entries have valid False.
      label: (n, N) int32, LABELS index of each primitive (ROLE[label] groups them).
      occupancy: (n, X, Y, Z) bool, `rasterize(grid, primitives[i])`.
      known_occupancy: (n, X, Y, Z) bool, occupancy outside the unknown region.
      q_start, q_goal: (n, 6) joint angles (radians).
      target_pos: (n, 3) flange position at q_goal; target_axis: (n, 3) flange z there (+x).
      witness: (n, M, 6) a collision-free joint path q_start -> q_goal (piecewise linear;
        every edge passes `edge_collision` on `occupancy`): the scene is solvable.
      seeds: (n,) uint32, the per-scene seeds.
      domain: static domain name; unknown_offset / unknown_shape: static (3,) int tuples, the
        unknown region = voxels offset .. offset + shape (each multiple of 8).
      config: static, the domain's settings the scenes were drawn with (`Domain.config_class`);
        `sample_one(domain, seeds[i], config)` regenerates scene i.
    """

    grid: VoxelGrid
    primitives: Primitives
    label: jax.Array
    occupancy: jax.Array
    known_occupancy: jax.Array
    q_start: jax.Array
    q_goal: jax.Array
    target_pos: jax.Array
    target_axis: jax.Array
    witness: jax.Array
    seeds: jax.Array
    domain: str = flax.struct.field(pytree_node=False)
    unknown_offset: tuple[int, int, int] = flax.struct.field(pytree_node=False)
    unknown_shape: tuple[int, int, int] = flax.struct.field(pytree_node=False)
    config: Any = flax.struct.field(pytree_node=False, default=None)

    @property
    def n(self) -> int:
        return int(self.q_start.shape[0])

    def __len__(self) -> int:
        return self.n

    @property
    def unknown_slices(self) -> tuple[slice, slice, slice]:
        return region_slices(self.unknown_offset, self.unknown_shape)

    def unknown_mask(self) -> np.ndarray:
        """(X, Y, Z) bool, True inside the unknown region."""
        mask = np.zeros(self.grid.shape, bool)
        mask[self.unknown_slices] = True
        return mask

    def crop_unknown(self, volume):
        """(..., X, Y, Z) -> (..., *unknown_shape): the sub-grid the predictors see."""
        return crop(volume, self.unknown_offset, self.unknown_shape)

    def take(self, index) -> Scenes:
        """The scenes at `index` (int, slice or index array) as a Scenes batch."""
        idx = np.atleast_1d(np.arange(self.n)[index])
        pick = lambda x: x[idx]
        return self.replace(**{f: jax.tree.map(pick, getattr(self, f)) for f in _BATCHED})

    def vmap_axes(self) -> Scenes:
        """An `in_axes` prefix for jax.vmap over scenes: grid unmapped, every other leaf 0."""
        axes = jax.tree.map(lambda _: 0, self)
        return axes.replace(grid=jax.tree.map(lambda _: None, self.grid))

    def mjcf(self, i: int, **kwargs) -> str:
        """MJCF of the UR10e plus scene i (see `scene_mjcf`)."""
        return scene_mjcf(self, i, **kwargs)


_BATCHED = ("primitives", "label", "occupancy", "known_occupancy", "q_start", "q_goal",
            "target_pos", "target_axis", "witness", "seeds")


# --------------------------------------------------------------------------------------------
# Domains and their registry (like Brax's environments)


@dataclasses.dataclass(frozen=True)
class Domain:
    """A scene family. `layout` and `populate` are traceable per-scene functions (vmapped);
    `config` below is an instance of `config_class`, static under jit.

    layout(key, config) -> dict with
      waypoints (5, 3): flange positions start -> ... -> goal of the witness path (approach +x);
      family () int32: index into `generate.FAMILY_SEEDS` (IK branch, chosen by the domain);
      anything else the domain's populate needs.
    populate(key, layout, witness_spheres (P, 4), config) -> (Primitives (n_variable,),
      label (n_variable,) int32, ok () bool): the obstacles and target, keeping
      `witness_spheres` clear by `config.clearance` metres (n_variable = config.n_variable).
      The pipeline adds layout["direct_spheres"] (D, 4), the spheres along the straight joint
      path q_start -> q_goal, so a domain can place obstacles that block it.
    config_class: the domain's settings (a frozen `settings.CorridorConfig` subclass: defaults
      and validation of every knob that governs how constrained a scene is); presets: named
      instances of it ("v1" = the distribution before the settings existed).
    The pipeline prepends `walls` and verifies everything on the voxel grid afterwards; with
    `require_blocked`, scenes whose straight joint path q_start -> q_goal meets no obstacle
    are resampled (so the task is not solved by the first, straight-line plan).
    """

    name: str
    description: str
    cabinet: Cabinet
    walls: Primitives
    wall_labels: np.ndarray
    layout: Callable[..., dict[str, Any]]
    populate: Callable[..., tuple[Primitives, jax.Array, jax.Array]]
    config_class: type
    presets: dict[str, Any] = dataclasses.field(default_factory=dict)
    require_blocked: bool = True

    def config_of(self, config=None):
        """`config` checked to be this domain's settings; None = the defaults."""
        if config is None:
            return self.config_class()
        if not isinstance(config, self.config_class):
            raise TypeError(f"domain {self.name!r} takes a {self.config_class.__name__}, got "
                            f"{type(config).__name__}")
        return config

    def n_primitives(self, config=None) -> int:
        """Primitives per scene (walls first) under `config` (None = the defaults)."""
        return int(self.walls.n) + self.config_of(config).n_variable

    def grid(self) -> VoxelGrid:
        return self.cabinet.grid()


_REGISTRY: dict[str, Domain] = {}


def register_domain(domain: Domain, *, overwrite: bool = False) -> Domain:
    """Add a domain under `domain.name` (ValueError if taken unless overwrite)."""
    if not isinstance(domain, Domain):
        raise TypeError(f"register_domain takes a Domain, got {type(domain).__name__}")
    shape = domain.cabinet.unknown_shape
    if any(s % 8 for s in shape):
        raise ValueError(f"domain {domain.name!r}: unknown_shape {shape} must be multiples of 8")
    if domain.name in _REGISTRY and not overwrite:
        raise ValueError(f"domain {domain.name!r} is already registered (pass overwrite=True)")
    _REGISTRY[domain.name] = domain
    return domain


def domain_names() -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY))


def get_domain(name) -> Domain:
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ValueError(f"unknown scene domain {name!r}; valid domains: "
                         f"{', '.join(domain_names())}")
    return _REGISTRY[name]


def preset(domain: str, name: str):
    """The named settings of `domain` (e.g. preset("pipes", "v1")); ValueError lists them."""
    dom = get_domain(domain)
    if name not in dom.presets:
        raise ValueError(f"domain {domain!r} has no preset {name!r}; presets: "
                         f"{', '.join(sorted(dom.presets))}")
    return dom.presets[name]


# --------------------------------------------------------------------------------------------
# MJCF

_RGBA = {
    WALL: (0.80, 0.70, 0.55, 1.0), FRAME: (0.72, 0.60, 0.45, 1.0),
    COUNTER: (0.55, 0.55, 0.58, 1.0), FLOOR: (0.45, 0.45, 0.47, 1.0),
    PIPE: (0.72, 0.45, 0.20, 1.0), VALVE: (0.85, 0.10, 0.10, 1.0),
    PARTITION: (0.70, 0.55, 0.38, 1.0), BOOK: (0.20, 0.35, 0.70, 1.0),
    BOX_OBJECT: (0.80, 0.65, 0.35, 1.0), BOTTLE: (0.20, 0.60, 0.35, 1.0),
    CAN: (0.75, 0.75, 0.80, 1.0), TARGET: (0.10, 0.85, 0.20, 1.0),
}
_PIPE_COLOURS = ((0.72, 0.45, 0.20), (0.92, 0.92, 0.90), (0.60, 0.62, 0.66), (0.15, 0.15, 0.15))
_BOOK_COLOURS = ((0.20, 0.35, 0.70), (0.70, 0.15, 0.15), (0.15, 0.55, 0.30), (0.85, 0.70, 0.20),
                 (0.45, 0.25, 0.55), (0.90, 0.45, 0.15), (0.25, 0.25, 0.28))


def _quat(rot: np.ndarray) -> np.ndarray:
    """Rotation matrix -> unit quaternion (w, x, y, z)."""
    m = rot
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + m[i, i] - m[j, j] - m[k, k], 1e-12))
        q = [0.0] * 4
        q[0] = (m[k, j] - m[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (m[j, i] + m[i, j]) / s
        q[1 + k] = (m[k, i] + m[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q)


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def world_xml(kind, pose, size, valid, label, *, alpha: dict[int, float] | None = None,
              target_pos=None) -> str:
    """Worldbody fragment (geoms of class "world") for one scene's primitives."""
    alpha = alpha or {}
    lines = []
    for j in np.flatnonzero(np.asarray(valid)):
        k, lab = int(kind[j]), int(label[j])
        rgb = _RGBA[lab][:3]
        if lab == PIPE:
            rgb = _PIPE_COLOURS[j % len(_PIPE_COLOURS)]
        elif lab == BOOK:
            rgb = _BOOK_COLOURS[(7 * j) % len(_BOOK_COLOURS)]
        rgba = (*rgb, alpha.get(lab, _RGBA[lab][3]))
        p = np.asarray(pose[j], np.float64)
        s = np.asarray(size[j], np.float64)
        geom_type = {CAPSULE: "capsule", BOX: "box", CYLINDER: "cylinder"}[k]
        gsize = s if k == BOX else s[:2]
        lines.append(
            f'<geom name="{LABELS[lab]}{j}" class="world" type="{geom_type}" '
            f'pos="{_fmt(p[:3, 3])}" quat="{_fmt(_quat(p[:3, :3]))}" size="{_fmt(gsize)}" '
            f'rgba="{_fmt(rgba)}"/>')
    if target_pos is not None:
        lines.append(f'<site name="target" pos="{_fmt(target_pos)}" size="0.012" '
                     f'rgba="0.1 1 0.2 0.9"/>')
    return "\n".join("    " + ln for ln in lines)


def scene_mjcf(scenes: Scenes, i: int, *, alpha: dict[int, float] | None = None,
               robot=None) -> str:
    """Complete MJCF (UR10e + scene i's valid primitives as class "world" geoms).

    World geoms only collide with the robot (contype/conaffinity), so cylinders never pair with
    boxes and the model loads in MJX. `alpha` maps labels to rgba alpha (rendering only).
    """
    i = int(i)
    if not 0 <= i < scenes.n:
        raise IndexError(f"scene index {i} out of range for {scenes.n} scenes")
    p = scenes.primitives
    xml = world_xml(np.asarray(p.kind[i]), np.asarray(p.pose[i]), np.asarray(p.size[i]),
                    np.asarray(p.valid[i]), np.asarray(scenes.label[i]), alpha=alpha,
                    target_pos=np.asarray(scenes.target_pos[i]))
    return mjcf_xml(robot if robot is not None else ur10e(), xml)


# --------------------------------------------------------------------------------------------
# Rejection sampling helpers (traceable, per scene)


def clearance(prims: Primitives, spheres: jax.Array) -> jax.Array:
    """(K,) smallest gap between each primitive and the spheres (P, 4) (negative = overlap)."""
    d = signed_distance(prims, spheres[:, :3])                  # (P, K)
    return jnp.min(d - spheres[:, 3:4], axis=0)


def take_prims(prims: Primitives, idx) -> Primitives:
    return jax.tree.map(lambda x: x[idx], prims)


def select(cands: Primitives, label: jax.Array, ok: jax.Array, group: jax.Array,
           quota: jax.Array, capacity: int, fixed: Primitives | None = None,
           gap_fixed: float = 0.0, gap_accepted: float | None = 0.0,
           capped: jax.Array | None = None, cap: int = 0,
           ) -> tuple[Primitives, jax.Array, jax.Array]:
    """Accept candidates in order, first come first served (a scan over the K candidates).

    cands (K,), ok (K,) bool, group (K,) int32 in [0, G), quota (G,) int32. A candidate is
    accepted when ok, its group is below quota, at most `cap` of the `capped` (K,) bool ones
    are taken, and it keeps `gap_fixed` from every valid `fixed` primitive and `gap_accepted`
    from every accepted one (None: overlaps allowed), tested both ways with `probes`. label
    (K,) int32 travels with each candidate. Returns (Primitives (capacity,) with valid marking
    the accepted ones, labels (capacity,), counts (G,)).
    """
    k = cands.kind.shape[0]
    pr = probes(cands)                                           # (K, 45, 3)
    if fixed is None:
        fixed = Primitives(jnp.zeros((1,), jnp.int32), jnp.broadcast_to(jnp.eye(4), (1, 4, 4)),
                           jnp.zeros((1, 3)), jnp.zeros((1,), bool))
    fixed_pr = probes(fixed).reshape(-1, 3)
    fixed_pr_valid = jnp.repeat(fixed.valid, PROBE_UNITS.shape[0])
    acc0 = take_prims(cands, jnp.zeros((capacity,), jnp.int32))
    acc0 = acc0.replace(valid=jnp.zeros((capacity,), bool))
    state0 = (acc0, jnp.zeros((capacity, PROBE_UNITS.shape[0], 3), jnp.float32),
              jnp.int32(0), jnp.zeros(quota.shape, jnp.int32),
              jnp.full((capacity,), label[0], jnp.int32), jnp.int32(0))
    capped = jnp.zeros((k,), bool) if capped is None else capped

    def one(c):
        return take_prims(cands, jnp.full((1,), c))

    def step(state, c):
        acc, acc_pr, n_acc, counts, acc_label, n_capped = state
        cand = one(c)
        g = group[c]
        free = ok[c] & (counts[g] < quota[g]) & (n_acc < capacity)
        free &= ~capped[c] | (n_capped < cap)
        # fixed set, both ways
        d_fix = jnp.min(signed_distance(fixed, pr[c]))           # candidate probes vs fixed
        d_fix2 = jnp.min(jnp.where(fixed_pr_valid, signed_distance(cand, fixed_pr)[:, 0],
                                   jnp.inf))
        free &= (d_fix > gap_fixed) & (d_fix2 > gap_fixed)
        if gap_accepted is not None:
            d_acc = jnp.min(signed_distance(acc, pr[c]))
            acc_valid_pr = jnp.repeat(acc.valid, PROBE_UNITS.shape[0])
            d_acc2 = jnp.min(jnp.where(acc_valid_pr,
                                       signed_distance(cand, acc_pr.reshape(-1, 3))[:, 0],
                                       jnp.inf))
            free &= (d_acc > gap_accepted) & (d_acc2 > gap_accepted)
        slot = jnp.minimum(n_acc, capacity - 1)
        new = jax.tree.map(lambda a, b: a.at[slot].set(b[0]), acc, cand)
        new = new.replace(valid=acc.valid.at[slot].set(True))
        acc = jax.tree.map(lambda a, b: jnp.where(free, a, b), new, acc)
        acc_pr = jnp.where(free, acc_pr.at[slot].set(pr[c]), acc_pr)
        n_acc = n_acc + free.astype(jnp.int32)
        counts = counts.at[g].add(free.astype(jnp.int32))
        acc_label = jnp.where(free, acc_label.at[slot].set(label[c]), acc_label)
        n_capped = n_capped + (free & capped[c]).astype(jnp.int32)
        return (acc, acc_pr, n_acc, counts, acc_label, n_capped), None

    (acc, _, _, counts, acc_label, _), _ = jax.lax.scan(step, state0, jnp.arange(k))
    clean = acc.replace(pose=jnp.where(acc.valid[:, None, None], acc.pose, jnp.eye(4)),
                        size=jnp.where(acc.valid[:, None], acc.size, 0.0))
    return clean, acc_label, counts
