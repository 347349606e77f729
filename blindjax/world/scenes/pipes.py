"""Valve under a sink (paper Sec. V): 5-12 pipes in a sink cabinet, a valve on the back wall.

The cabinet (`common.CABINET`): interior 0.48 m deep x 0.80 m wide x 0.64 m high at
x 0.60..1.08, y -0.40..0.40, z -0.60..0.04 (the robot base is at the origin, 4 cm below the
counter top); a face frame narrows the opening to 0.74 x 0.58 m. Pipes are capsules of radius
1-3 cm: about 60 % span the full width (wall to wall along y) at random depth and height with a
slight slope, the others are vertical (full height or drains from the top), angled (back wall to
a side wall or the floor) or partial (stubs from the back or a side wall). The valve is a stub
and a hand wheel (cylinder) on the back wall; q_goal puts the flange `goal_standoff` in front of
the wheel. `PipesConfig` holds the knobs of how constrained a scene is; `PRESETS` names them.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from blindjax.errors import config_error
from blindjax.world import CAPSULE, CYLINDER
from blindjax.world.scenes import common
from blindjax.world.scenes.generate import family_index
from blindjax.world.scenes.settings import CorridorConfig, at_least, between, ordered

CAB = common.CABINET

(_XW0, _YW0, _ZW0), (_XW1, _YW1, _ZW1) = CAB.wall_centres       # wall mid-planes
(_XF0, _YF0, _ZF0), (_XF1, _YF1, _ZF1) = CAB.faces              # interior faces
_OPEN_LO, _OPEN_HI = common.opening(CAB, face_frame=True)
Z_ABOVE = (-0.46, -0.24)   # flange heights for wrist 1 above the flange (band fits the opening)
Z_BELOW = (-0.32, -0.10)   # ... for wrist 1 below
Z_SPLIT = -0.28
Y_RANGE = (-0.26, 0.26)


@dataclasses.dataclass(frozen=True)
class PipesConfig(CorridorConfig):
    """How constrained a pipes scene is (`CorridorConfig` has the corridor and entry knobs).
    The defaults are the `paper` preset: clearance, direct_probability and max_blockers as
    calibrated against the paper's CHS row (results/tables/calibration_cpu).

    min_pipes, max_pipes: pipe segments per scene (paper: 5-12); span_fraction of them span
      the cabinet wall to wall. radius_min, radius_max: pipe radius (m).
    max_blockers: at most this many pipes are placed across the straight q_start -> q_goal
      path, from 5 candidates at each of its blocker_points points farthest from the witness.
    pipe_gap, target_gap: metres a pipe keeps from the other pipes and from the valve.
    span_candidates, other_candidates: candidates drawn per scene; the first that pass the
      checks are taken, so tighter settings may need more to fill the pipe count.
    """

    clearance: float = 0.02
    direct_probability: float = 0.1
    min_pipes: int = 5
    max_pipes: int = 12
    span_fraction: float = 0.6
    radius_min: float = 0.01
    radius_max: float = 0.03
    max_blockers: int = 4
    blocker_points: int = 8
    pipe_gap: float = 0.005
    target_gap: float = 0.01
    span_candidates: int = 40
    other_candidates: int = 32

    def __post_init__(self):
        super().__post_init__()
        at_least(self, "min_pipes", 0)
        at_least(self, "max_pipes", 1)
        ordered(self, "min_pipes", "max_pipes")
        between(self, "span_fraction", 0.0, 1.0)
        if not self.radius_min > 0:
            raise config_error("radius_min", self.radius_min, "> 0")
        ordered(self, "radius_min", "radius_max")
        for name in ("max_blockers", "pipe_gap", "target_gap"):
            at_least(self, name, 0)
        for name in ("blocker_points", "span_candidates", "other_candidates"):
            at_least(self, name, 1)

    @property
    def n_variable(self) -> int:
        return self.max_pipes + 2          # the pipes, the valve's stub and wheel


@dataclasses.dataclass(frozen=True)
class EmptyConfig(CorridorConfig):
    """The "empty" domain: the pipes layout (corridor and entry knobs) without obstacles."""

    @property
    def n_variable(self) -> int:
        return 2


def _u(key, shape=(), lo=0.0, hi=1.0):
    return jax.random.uniform(key, shape, minval=lo, maxval=hi)


def _flange_heights(key, wrist_above, shape=()):
    lo = jnp.where(wrist_above, Z_ABOVE[0], Z_BELOW[0])
    hi = jnp.where(wrist_above, Z_ABOVE[1], Z_BELOW[1])
    return _u(key, shape) * (hi - lo) + lo


def valve(y, z, wheel_radius):
    """Stub (capsule along -x from inside the back wall) and hand wheel (cylinder, 1.6 cm
    thick, its front face 6.6 cm in front of the back wall); returns (prims, front face x)."""
    centre = _XF1 - 0.058
    front = centre - 0.008
    stub = common.segments(CAPSULE, jnp.stack([_XW1, y, z]), jnp.stack([front + 0.012, y, z]),
                           0.012)
    wheel = common.segments(CYLINDER, jnp.stack([centre + 0.008, y, z]),
                            jnp.stack([front, y, z]), wheel_radius)
    return common.cat(jax.tree.map(lambda a: a[None], stub),
                      jax.tree.map(lambda a: a[None], wheel)), front


def cabinet_layout(key, target_y, target_z, target_front_x, wrist_above, x_start,
                   config: CorridorConfig, z_range=None):
    """Witness polyline: start -> in front of the entry point -> insert to depth x_v -> shift to
    the target's line -> goal, all with the approach axis +x.

    The entry point is at least `config.entry_offset` from the target's line (except with
    probability `config.direct_probability`, a straight insertion); the start is anywhere in
    front of the opening, so the straight joint path q_start -> q_goal crosses the cabinet
    where obstacles may block it while the witness stays clear.
    """
    ks = jax.random.split(key, 8)
    x_goal = target_front_x - CAB.goal_standoff
    lo = jnp.where(wrist_above, Z_ABOVE[0], Z_BELOW[0]) if z_range is None else z_range[0]
    hi = jnp.where(wrist_above, Z_ABOVE[1], Z_BELOW[1]) if z_range is None else z_range[1]
    cand = jnp.stack([_u(ks[0], (16,), *Y_RANGE), _u(ks[1], (16,), 0.0, 1.0) * (hi - lo) + lo],
                     -1)
    far = jnp.linalg.norm(cand - jnp.stack([target_y, target_z]), axis=-1) > config.entry_offset
    entry = cand[jnp.argmax(far)]
    direct = jax.random.bernoulli(ks[2], config.direct_probability) | ~far.any()
    y_e = jnp.where(direct, target_y, entry[0])
    z_e = jnp.where(direct, target_z, entry[1])
    y_s = _u(ks[3], (), *Y_RANGE)
    z_s = _u(ks[4], (), 0.0, 1.0) * (hi - lo) + lo
    x_v = _u(ks[5], (), CAB.lo[0] + 0.10, x_goal - 0.10)
    goal = jnp.stack([x_goal, target_y, target_z])
    waypoints = jnp.stack([jnp.stack([x_start, y_s, z_s]), jnp.stack([x_start, y_e, z_e]),
                           jnp.stack([x_v, y_e, z_e]), jnp.stack([x_v, target_y, target_z]),
                           goal])
    return {"waypoints": waypoints, "family": family_index(target_y, wrist_above)}


def layout(key, config: CorridorConfig):
    ks = jax.random.split(key, 4)
    y = _u(ks[0], (), *Y_RANGE)
    z = _u(ks[1], (), Z_ABOVE[0], Z_BELOW[1])
    wheel_radius = _u(ks[2], (), 0.03, 0.04)
    prims, front = valve(y, z, wheel_radius)
    out = cabinet_layout(ks[3], y, z, front, z < Z_SPLIT, _OPEN_LO[0] - CAB.start_setback, config)
    out["target_prims"] = prims
    return out


def _span_pipes(key, k, radius):
    ks = jax.random.split(key, 5)
    r = _u(ks[0], (k,), *radius)
    x = _u(ks[1], (k,), _XF0 + 0.02, _XF1 - 0.02)
    z = _u(ks[2], (k,), _ZF0 + 0.035, _ZF1 - 0.035)
    dz = _u(ks[3], (k,), -0.03, 0.03)
    dx = _u(ks[4], (k,), -0.05, 0.05)
    p0 = jnp.stack([x - dx, jnp.full(k, _YW0), z - dz], -1)
    p1 = jnp.stack([x + dx, jnp.full(k, _YW1), z + dz], -1)
    return p0, p1, r


def _other_pipes(key, k, radius):
    """Vertical (full height or drain from the top), angled, partial (from back or side)."""
    ks = jax.random.split(key, 12)
    r = _u(ks[0], (k,), *radius)
    kind = jax.random.randint(ks[1], (k,), 0, 4)
    x = _u(ks[2], (k,), _XF0 + 0.04, _XF1 - 0.04)
    y = _u(ks[3], (k,), _YF0 + 0.04, _YF1 - 0.04)
    z = _u(ks[4], (k,), _ZF0 + 0.04, _ZF1 - 0.04)
    x2 = _u(ks[5], (k,), _XF0 + 0.04, _XF1 - 0.04)
    y2 = _u(ks[6], (k,), _YF0 + 0.04, _YF1 - 0.04)
    z2 = _u(ks[7], (k,), _ZF0 + 0.04, _ZF1 - 0.04)
    side = jnp.where(jax.random.bernoulli(ks[8], 0.5, (k,)), _YW0, _YW1)
    full = jax.random.bernoulli(ks[9], 0.5, (k,))
    to_floor = jax.random.bernoulli(ks[10], 0.3, (k,))
    along_x = jax.random.bernoulli(ks[11], 0.5, (k,))
    # 0 vertical: top -> floor or top -> z (drain)
    v0 = jnp.stack([x, y, jnp.full(k, _ZW1)], -1)
    v1 = jnp.stack([x, y, jnp.where(full, _ZW0, z)], -1)
    # 1 angled: back wall -> side wall (or floor)
    a0 = jnp.stack([jnp.full(k, _XW1), y, z], -1)
    a1 = jnp.where(to_floor[:, None], jnp.stack([x2, y2, jnp.full(k, _ZW0)], -1),
                   jnp.stack([x2, side, z2], -1))
    # 2 partial along x from the back wall, 3 partial along y from a side wall
    b0 = jnp.where(along_x[:, None], jnp.stack([jnp.full(k, _XW1), y, z], -1),
                   jnp.stack([x, side, z], -1))
    b1 = jnp.where(along_x[:, None], jnp.stack([x2, y, z], -1), jnp.stack([x, y2, z], -1))
    # 3 bent pair member: floor -> side wall diagonal (drain trap)
    c0 = jnp.stack([x, y, jnp.full(k, _ZW0)], -1)
    c1 = jnp.stack([x2, side, z2], -1)
    return common.choose(kind, [v0, a0, b0, c0]), common.choose(kind, [v1, a1, b1, c1]), r


def _blockers(key, direct_spheres, witness_spheres, n_points, radius):
    """Candidate pipes through the points of the straight q_start -> q_goal path that lie in
    the cabinet farthest from the witness path: for each point a span pipe, a full-height
    vertical pipe, a drain from the top, a stub from the nearer side wall and one from the back
    wall (5 * n_points candidates, grouped 0 = span, 1 = other)."""
    ks = jax.random.split(key, 2)
    c = direct_spheres[:, :3]
    inside = jnp.all((c > jnp.array([_XF0 + 0.03, _YF0 + 0.05, _ZF0 + 0.04]))
                     & (c < jnp.array([_XF1 - 0.03, _YF1 - 0.05, _ZF1 - 0.04])), axis=-1)
    d = jnp.linalg.norm(c[:, None] - witness_spheres[None, :, :3], axis=-1)
    gap = jnp.min(d - witness_spheres[None, :, 3], axis=1)
    _, idx = jax.lax.top_k(jnp.where(inside, gap, -jnp.inf), n_points)
    p = c[idx] + _u(ks[0], (n_points, 3), -0.01, 0.01)
    r = _u(ks[1], (5 * n_points,), *radius)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    k = n_points
    side = jnp.where(y < 0.0, _YW0, _YW1)
    y_end = y - jnp.sign(side) * 0.06
    p0 = jnp.concatenate([
        jnp.stack([x, jnp.full(k, _YW0), z], -1),            # span
        jnp.stack([x, y, jnp.full(k, _ZW0)], -1),            # vertical, full height
        jnp.stack([x, y, jnp.full(k, _ZW1)], -1),            # drain from the top
        jnp.stack([x, side, z], -1),                         # stub from the side wall
        jnp.stack([jnp.full(k, _XW1), y, z], -1)])           # stub from the back wall
    p1 = jnp.concatenate([
        jnp.stack([x, jnp.full(k, _YW1), z], -1),
        jnp.stack([x, y, jnp.full(k, _ZW1)], -1),
        jnp.stack([x, y, z - 0.06], -1),
        jnp.stack([x, y_end, z], -1),
        jnp.stack([x - 0.06, y, z], -1)])
    group = jnp.concatenate([jnp.zeros(k, jnp.int32), jnp.ones(4 * k, jnp.int32)])
    valid = jnp.repeat(jnp.isfinite(gap[idx])[None], 5, axis=0).reshape(-1)
    return p0, p1, r, group, valid


def populate(key, layout, spheres, config: PipesConfig):
    cfg = config
    ks = jax.random.split(key, 5)
    n = jax.random.randint(ks[0], (), cfg.min_pipes, cfg.max_pipes + 1)
    n_span = jnp.round(cfg.span_fraction * n).astype(jnp.int32)
    quota = jnp.stack([n_span, n - n_span])
    target = layout["target_prims"]
    radius = (cfg.radius_min, cfg.radius_max)
    n_span_c, n_other_c = cfg.span_candidates, cfg.other_candidates

    # candidates: first the pipes across the straight start-goal path (at most max_blockers
    # are taken), then span pipes and others shuffled together
    b0, b1, br, bg, bvalid = _blockers(ks[4], layout["direct_spheres"], spheres,
                                       cfg.blocker_points, radius)
    s0, s1, sr = _span_pipes(ks[1], n_span_c, radius)
    o0, o1, orad = _other_pipes(ks[2], n_other_c, radius)
    order = jax.random.permutation(ks[3], n_span_c + n_other_c)
    p0 = jnp.concatenate([b0, jnp.concatenate([s0, o0])[order]])
    p1 = jnp.concatenate([b1, jnp.concatenate([s1, o1])[order]])
    r = jnp.concatenate([br, jnp.concatenate([sr, orad])[order]])
    group = jnp.concatenate([bg, jnp.concatenate([jnp.zeros(n_span_c, jnp.int32),
                                                  jnp.ones(n_other_c, jnp.int32)])[order]])
    k = r.shape[0]
    cands = common.segments(CAPSULE, p0, p1, r)
    length_ok = jnp.linalg.norm(p1 - p0, axis=-1) > 0.08
    ok = (common.clearance(cands, spheres) > cfg.clearance) & length_ok
    ok &= jnp.concatenate([bvalid, jnp.ones(k - bvalid.shape[0], bool)])
    pipes, _, counts = common.select(
        cands, jnp.full((k,), common.PIPE, jnp.int32), ok, group, quota, cfg.max_pipes,
        fixed=target, gap_fixed=cfg.target_gap, gap_accepted=cfg.pipe_gap,
        capped=jnp.arange(k) < bvalid.shape[0], cap=cfg.max_blockers)
    prims = common.cat(pipes, target)
    label = jnp.concatenate([jnp.full((cfg.max_pipes,), common.PIPE, jnp.int32),
                             jnp.full((target.n,), common.VALVE, jnp.int32)])
    return prims, label, jnp.all(counts == quota)


def populate_empty(key, layout, spheres, config: EmptyConfig):
    del key, spheres, config
    target = layout["target_prims"]
    return target, jnp.full((target.n,), common.VALVE, jnp.int32), jnp.bool_(True)


_walls, _wall_labels = common.cabinet_walls(CAB, face_frame=True, counter=True)

# Named settings, each spelled out so that it stays put when the defaults change. "paper": the
# defaults, calibrated against the paper's CHS row (experiments/calibrate.py setting t1, chosen
# on 24 CPU scenes: results/tables/calibration_cpu). "v1": the distribution before the settings
# existed (commit 29a414e).
PRESETS = {
    "paper": PipesConfig(clearance=0.02, clearance_from_link=3, direct_probability=0.1,
                         entry_offset=0.12, min_pipes=5, max_pipes=12, span_fraction=0.6,
                         radius_min=0.01, radius_max=0.03, max_blockers=4, blocker_points=8,
                         pipe_gap=0.005, target_gap=0.01, span_candidates=40,
                         other_candidates=32),
    "v1": PipesConfig(clearance=0.04, clearance_from_link=3, direct_probability=0.35,
                      entry_offset=0.12, min_pipes=5, max_pipes=12, span_fraction=0.6,
                      radius_min=0.01, radius_max=0.03, max_blockers=2, blocker_points=8,
                      pipe_gap=0.005, target_gap=0.01, span_candidates=40, other_candidates=32),
}
EMPTY_PRESETS = {
    "v1": EmptyConfig(clearance=0.04, clearance_from_link=3, direct_probability=0.35,
                      entry_offset=0.12),
}

PIPES = common.register_domain(common.Domain(
    name="pipes",
    description="valve under a sink cabinet behind 5-12 pipes (radius 1-3 cm)",
    cabinet=CAB, walls=_walls, wall_labels=_wall_labels, layout=layout, populate=populate,
    config_class=PipesConfig, presets=PRESETS))

EMPTY = common.register_domain(common.Domain(
    name="empty",
    description="the sink cabinet with only the valve (a trivial domain for fast tests)",
    cabinet=CAB, walls=_walls, wall_labels=_wall_labels, layout=layout, populate=populate_empty,
    config_class=EmptyConfig, presets=EMPTY_PRESETS, require_blocked=False))

