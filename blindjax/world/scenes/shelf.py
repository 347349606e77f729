"""Object retrieval from a cluttered bookshelf (paper Sec. V): 1-4 partitions, 6-12 objects.

The bookshelf compartment has the cabinet's interior (0.48 x 0.80 x 0.64 m, see
`common.CABINET`) with an open front. Partitions are 1.8 cm boards: vertical dividers (full or
partial depth and height) and horizontal boards (full or partial width and depth). Objects rest
on the floor or on a horizontal board: books (upright, leaning or lying), boxes, bottles
(capsules, upright or lying) and cans (cylinders). The target (an upright box or can, 12-22 cm
tall) stands at the back, on the floor or on a board; q_goal puts the flange `goal_standoff` in front
of it, 11 cm above its support. `ShelfConfig` holds the knobs of how constrained a scene is;
`PRESETS` names them.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from blindjax.world import CAPSULE, CYLINDER
from blindjax.world.scenes import common
from blindjax.world.scenes.pipes import Y_RANGE, cabinet_layout
from blindjax.world.scenes.settings import CorridorConfig, at_least, ordered

CAB = common.CABINET
FLANGE_HEIGHT = 0.11          # above the target's support
BOARD_TOP = (-0.40, -0.33)    # a board holding the target (the arm's band must fit above it)
Z_ABOVE = (-0.49, -0.21)      # flange heights with wrist 1 above the flange

(_XW0, _YW0, _ZW0), (_XW1, _YW1, _ZW1) = CAB.wall_centres
(_XF0, _YF0, _ZF0), (_XF1, _YF1, _ZF1) = CAB.faces
_T = CAB.wall_half
_OPEN_LO, _OPEN_HI = common.opening(CAB, face_frame=False)
_X_FRONT = CAB.lo[0]


@dataclasses.dataclass(frozen=True)
class ShelfConfig(CorridorConfig):
    """How constrained a shelf scene is (`CorridorConfig` has the corridor and entry knobs).
    The defaults are the `paper` preset: clearance, direct_probability and max_blockers as
    calibrated against the paper's CHS row (results/tables/calibration_cpu).

    min_partitions, max_partitions: boards per scene (paper: 1-4), the board holding the
      target included. min_objects, max_objects: household objects (paper: 6-12).
    max_blockers: at most this many objects are placed under the straight q_start -> q_goal
      path, from 2 candidates at each of its blocker_points points farthest from the witness.
    partition_gap: metres a partition keeps from the target; object_gap: an object from the
      target, the partitions and the other objects.
    partition_candidates, object_candidates: candidates drawn per scene; the first that pass
      the checks are taken, so tighter settings may need more to fill the counts.
    """

    clearance: float = 0.0
    direct_probability: float = 0.0
    min_partitions: int = 2
    max_partitions: int = 4
    min_objects: int = 9
    max_objects: int = 12
    max_blockers: int = 12
    blocker_points: int = 16
    partition_gap: float = 0.005
    object_gap: float = 0.002
    partition_candidates: int = 48
    object_candidates: int = 96

    def __post_init__(self):
        super().__post_init__()
        for lo, hi in (("min_partitions", "max_partitions"), ("min_objects", "max_objects")):
            at_least(self, lo, 0)
            at_least(self, hi, 1)
            ordered(self, lo, hi)
        for name in ("max_blockers", "partition_gap", "object_gap"):
            at_least(self, name, 0)
        for name in ("blocker_points", "partition_candidates", "object_candidates"):
            at_least(self, name, 1)

    @property
    def n_variable(self) -> int:
        return 1 + self.max_partitions + self.max_objects + 1  # board, partitions, objects, target


def _u(key, shape=(), lo=0.0, hi=1.0):
    return jax.random.uniform(key, shape, minval=lo, maxval=hi)


def _slab(lo, hi, valid=True):
    """Axis-aligned boards from (..., 3) corners."""
    return common.boxes(0.5 * (lo + hi), jnp.eye(3), 0.5 * (hi - lo), valid)


def layout(key, config: ShelfConfig):
    ks = jax.random.split(key, 9)
    is_box = jax.random.bernoulli(ks[0], 0.5)
    a = _u(ks[1], (), 0.03, 0.045)
    hh = _u(ks[2], (), 0.06, 0.11)
    on_board = jax.random.bernoulli(ks[3], 0.4)
    board_top = _u(ks[4], (), *BOARD_TOP)
    support = jnp.where(on_board, board_top, _ZF0)
    y = _u(ks[5], (), *Y_RANGE)
    xc = _XF1 - 0.01 - a
    centre = jnp.stack([xc, y, support + hh])
    box = common.boxes(centre, jnp.eye(3), jnp.stack([a, _u(ks[6], (), 0.03, 0.05), hh]))
    can = common.segments(CYLINDER, centre - jnp.array([0.0, 0.0, 1.0]) * hh,
                          centre + jnp.array([0.0, 0.0, 1.0]) * hh, a)
    target = jax.tree.map(lambda b, c: jnp.where(is_box, b, c)[None], box, can)
    board_front = _X_FRONT + _u(ks[7], (), 0.0, 0.10)
    board = _slab(jnp.stack([board_front, _YW0, board_top - 2 * _T])[None],
                  jnp.stack([_XW1, _YW1, board_top])[None], on_board[None])
    z_goal = support + FLANGE_HEIGHT
    # a target on a board is entered at its own height (the board spans the full depth);
    # one on the floor from its height or above
    z_lo = z_goal
    z_hi = jnp.where(on_board, z_goal, Z_ABOVE[1])
    out = cabinet_layout(ks[8], y, z_goal, xc - a, jnp.bool_(True),
                         _OPEN_LO[0] - CAB.start_setback, config, z_range=(z_lo, z_hi))
    out.update(target_prims=target, board=board)
    return out


def _partition_candidates(key, k):
    ks = jax.random.split(key, 13)
    vertical = jax.random.bernoulli(ks[0], 0.6, (k,))
    # vertical dividers (board in the x-z plane at y)
    y = _u(ks[1], (k,), -0.33, 0.33)
    depth = _u(ks[2], (k,), 0.15, 0.40)
    xmode = jax.random.randint(ks[3], (k,), 0, 3)                 # full, back part, front part
    x0 = jnp.select([xmode == 0, xmode == 1], [_X_FRONT + _u(ks[4], (k,), 0.0, 0.04),
                                               _XW1 - depth], _X_FRONT)
    x1 = jnp.where(xmode == 2, _X_FRONT + depth, _XW1)
    full_h = jax.random.bernoulli(ks[5], 0.6, (k,))
    z1 = jnp.where(full_h, _ZW1, _u(ks[6], (k,), -0.45, -0.20))
    v_lo = jnp.stack([x0, y - _T, jnp.full(k, _ZW0)], -1)
    v_hi = jnp.stack([x1, y + _T, z1], -1)
    # horizontal boards (x-y plane, top surface at z)
    z = _u(ks[7], (k,), -0.50, -0.05)
    full_w = jax.random.bernoulli(ks[8], 0.5, (k,))
    cut = _u(ks[9], (k,), -0.2, 0.2)
    from_left = jax.random.bernoulli(ks[10], 0.5, (k,))
    ya = jnp.where(full_w | from_left, _YW0, cut)
    yb = jnp.where(full_w | ~from_left, _YW1, cut)
    full_d = jax.random.bernoulli(ks[11], 0.5, (k,))
    hx0 = jnp.where(full_d, _X_FRONT, _XW1 - 0.2 - 0.25 * _u(ks[12], (k,)))
    h_lo = jnp.stack([hx0, ya, z - 2 * _T], -1)
    h_hi = jnp.stack([jnp.full(k, _XW1), yb, z], -1)
    lo = jnp.where(vertical[:, None], v_lo, h_lo)
    hi = jnp.where(vertical[:, None], v_hi, h_hi)
    return _slab(lo, hi)


def _is_horizontal(prims):
    return prims.valid & (prims.size[..., 2] < 1.1 * _T)


def _object_candidates(key, k, supports, xy_first=None):
    """Books, boxes, bottles, cans resting on the floor or a horizontal board in `supports`,
    at random (x, y) except the first len(xy_first) ones, placed at xy_first (m, 2)."""
    ks = jax.random.split(key, 20)
    kind = jax.random.choice(ks[0], 4, (k,), p=jnp.array([0.4, 0.25, 0.2, 0.15]))
    x = _u(ks[1], (k,), _X_FRONT + 0.06, _XF1 - 0.08)
    y = _u(ks[2], (k,), _YF0 + 0.07, _YF1 - 0.07)
    if xy_first is not None:
        x = x.at[:xy_first.shape[0]].set(xy_first[:, 0])
        y = y.at[:xy_first.shape[0]].set(xy_first[:, 1])
    centre0 = jnp.stack([x, y, jnp.zeros(k)], -1)
    # books: depth along x, thickness along y, height along z; upright, leaning or lying
    book_half = jnp.stack([_u(ks[3], (k,), 0.07, 0.11), _u(ks[4], (k,), 0.01, 0.03),
                           _u(ks[5], (k,), 0.08, 0.15)], -1)
    pose_mode = jax.random.choice(ks[6], 3, (k,), p=jnp.array([0.55, 0.25, 0.2]))
    lean = jnp.where(jax.random.bernoulli(ks[7], 0.5, (k,)), 1.0, -1.0) * _u(ks[8], (k,), 0.15,
                                                                              0.4)
    roll = jnp.select([pose_mode == 1, pose_mode == 2], [lean, jnp.pi / 2], 0.0)
    yaw = jnp.where(pose_mode == 2, _u(ks[9], (k,), -jnp.pi, jnp.pi),
                    _u(ks[9], (k,), -0.15, 0.15))
    book = common.boxes(centre0, jnp.matmul(common.rot_z(yaw), common.rot_x(roll), precision="highest"), book_half)
    box = common.boxes(centre0, common.rot_z(_u(ks[10], (k,), -0.8, 0.8)),
                       _u(ks[11], (k, 3), 0.03, 0.09))
    # bottles: capsules, upright or lying along a random horizontal direction
    upright = jax.random.bernoulli(ks[12], 0.7, (k,))
    phi = _u(ks[13], (k,), -jnp.pi, jnp.pi)
    axis = jnp.where(upright[:, None], jnp.array([0.0, 0.0, 1.0]),
                     jnp.stack([jnp.cos(phi), jnp.sin(phi), jnp.zeros(k)], -1))
    hl = _u(ks[14], (k,), 0.04, 0.09)
    bottle = common.segments(CAPSULE, centre0 - axis * hl[:, None], centre0 + axis * hl[:, None],
                             _u(ks[15], (k,), 0.03, 0.045))
    ch = _u(ks[16], (k,), 0.04, 0.08)[:, None] * jnp.array([0.0, 0.0, 1.0])
    can = common.segments(CYLINDER, centre0 - ch, centre0 + ch, _u(ks[17], (k,), 0.03, 0.05))
    objs = common.choose(kind, [book, box, bottle, can])
    labels = jnp.array([common.BOOK, common.BOX_OBJECT, common.BOTTLE, common.CAN])[kind]
    # support: the floor or a horizontal board under (x, y), chosen at random
    horiz = _is_horizontal(supports)
    centre_s = supports.pose[:, :3, 3]
    lo_s = centre_s - supports.size
    hi_s = centre_s + supports.size
    covers = (horiz[None] & (x[:, None] > lo_s[None, :, 0] + 0.02)
              & (x[:, None] < hi_s[None, :, 0] - 0.02) & (y[:, None] > lo_s[None, :, 1] + 0.02)
              & (y[:, None] < hi_s[None, :, 1] - 0.02))
    tops = jnp.concatenate([jnp.array([_ZF0]), hi_s[:, 2]])
    covers = jnp.concatenate([jnp.ones((k, 1), bool), covers], axis=1)
    score = jnp.where(covers, _u(ks[18], covers.shape), -1.0)
    top = tops[jnp.argmax(score, axis=1)]
    z = top + (objs.pose[:, 2, 3] - common.aabb(objs)[0][:, 2]) + 0.001
    objs = objs.replace(pose=objs.pose.at[:, 2, 3].set(z))
    return objs, labels


def _inside(prims):
    """Each primitive's bounding box lies inside the interior (the walls' faces)."""
    lo, hi = common.aabb(prims)
    return (jnp.all(lo >= jnp.array([_X_FRONT, _YF0, _ZF0]) - 1e-4, axis=-1)
            & jnp.all(hi <= jnp.array([_XF1, _YF1, _ZF1]) + 1e-4, axis=-1))


def populate(key, layout, spheres, config: ShelfConfig):
    cfg = config
    ks = jax.random.split(key, 4)
    target, board = layout["target_prims"], layout["board"]
    forced = board.valid[0].astype(jnp.int32)
    n_part = jax.random.randint(ks[0], (), cfg.min_partitions, cfg.max_partitions + 1)
    quota_p = jnp.maximum(n_part - forced, 0)[None]
    n_part_c = cfg.partition_candidates
    cands = _partition_candidates(ks[1], n_part_c)
    ok = common.clearance(cands, spheres) > cfg.clearance
    parts, _, counts_p = common.select(
        cands, jnp.full((n_part_c,), common.PARTITION, jnp.int32), ok,
        jnp.zeros(n_part_c, jnp.int32), quota_p, cfg.max_partitions,
        fixed=target, gap_fixed=cfg.partition_gap, gap_accepted=None)
    structure = common.cat(board, parts)
    n_obj = jax.random.randint(ks[2], (), cfg.min_objects, cfg.max_objects + 1)
    fixed = common.cat(target, structure)
    zeros = lambda k: jnp.zeros(k, jnp.int32)
    # candidates: the first kb under the straight start-goal path (away from the witness; at
    # most max_blockers of them are taken), the others anywhere
    kb = 2 * cfg.blocker_points
    far = jnp.tile(_far_points(layout["direct_spheres"], spheres, cfg.blocker_points), (2, 1))
    k = kb + cfg.object_candidates
    objs, obj_labels = _object_candidates(ks[3], k, structure, far)
    ok = (common.clearance(objs, spheres) > cfg.clearance) & _inside(objs)
    objects, labels, counts_o = common.select(
        objs, obj_labels, ok, zeros(k), n_obj[None], cfg.max_objects, fixed=fixed,
        gap_fixed=cfg.object_gap, gap_accepted=cfg.object_gap, capped=jnp.arange(k) < kb,
        cap=cfg.max_blockers)
    prims = common.cat(structure, objects, target)
    label = jnp.concatenate([jnp.full((1 + cfg.max_partitions,), common.PARTITION, jnp.int32),
                             labels, jnp.full((1,), common.TARGET, jnp.int32)])
    ok = (counts_p[0] == quota_p[0]) & (counts_o[0] == n_obj)
    return prims, label, ok


def _far_points(direct_spheres, witness_spheres, n):
    """(n, 2) x, y of the straight-path sphere centres in the shelf farthest from the witness."""
    c = direct_spheres[:, :3]
    inside = jnp.all((c > jnp.array([_X_FRONT + 0.05, _YF0 + 0.07, _ZF0]))
                     & (c < jnp.array([_XF1 - 0.07, _YF1 - 0.07, _ZF1])), axis=-1)
    d = jnp.linalg.norm(c[:, None] - witness_spheres[None, :, :3], axis=-1)
    gap = jnp.min(d - witness_spheres[None, :, 3], axis=1)
    _, idx = jax.lax.top_k(jnp.where(inside, gap, -jnp.inf), n)
    return c[idx, :2]


_walls, _wall_labels = common.cabinet_walls(CAB, face_frame=False, counter=False)

# Named settings, each spelled out so that it stays put when the defaults change. "paper": the
# defaults, calibrated against the paper's CHS row (experiments/calibrate.py setting t4, chosen
# on 24 CPU scenes: results/tables/calibration_cpu; t2 until 2026-12-23). "v1": the
# distribution before the settings existed (commit 29a414e).
PRESETS = {
    "paper": ShelfConfig(clearance=0.0, clearance_from_link=3, direct_probability=0.0,
                         entry_offset=0.12, min_partitions=2, max_partitions=4, min_objects=9,
                         max_objects=12, max_blockers=12, blocker_points=16, partition_gap=0.005,
                         object_gap=0.002, partition_candidates=48, object_candidates=96),
    "v1": ShelfConfig(clearance=0.04, clearance_from_link=3, direct_probability=0.25,
                      entry_offset=0.12, min_partitions=1, max_partitions=4, min_objects=6,
                      max_objects=12, max_blockers=2, blocker_points=8, partition_gap=0.005,
                      object_gap=0.002, partition_candidates=48, object_candidates=96),
}

SHELF = common.register_domain(common.Domain(
    name="shelf",
    description="target at the back of a bookshelf with 1-4 partitions and 6-12 objects",
    cabinet=CAB, walls=_walls, wall_labels=_wall_labels, layout=layout, populate=populate,
    config_class=ShelfConfig, presets=PRESETS))
