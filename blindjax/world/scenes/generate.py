"""The batched scene pipeline shared by every domain, and the public `sample` / `sample_one`.

Per scene (vmapped; one jit per domain, settings and batch size):
  1. `domain.layout(key, config)`: target, start and the witness polyline (flange positions).
  2. IK along the polyline: the goal from the domain's branch seed (`FAMILY_SEEDS`), then
     warm-started damped least squares back to the start (`ik_candidates`, ~3 cm steps). The
     result is the witness path q_start -> q_goal, continuous and on one IK branch.
  3. `domain.populate(key, layout, spheres, config)`: obstacles and target; candidates
     within `config.clearance` of the witness path's spheres or overlapping each other are
     rejected. Domains place a few candidates across the straight joint path on purpose.
  4. Rasterization, equal to `rasterize(grid, walls + obstacles)`: the walls once per domain,
     the obstacles over a window around the cabinet.
  5. `distance_field` and the contract's sphere/EDT tests: q_start, q_goal and every witness
     edge (`edge_collision`) must be free; with `domain.require_blocked` the straight joint
     path q_start -> q_goal must run into an obstacle (so the task is not solved by the first,
     straight plan).
A scene that fails a check is regenerated from (seed, attempt + 1); scene i depends only on
seeds[i] and the domain's settings `config` (`Domain.config_class`, None = its defaults), so
`sample_one(domain, seeds[i], config)` equals index i of any batch.
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax.world import (
    Primitives,
    distance_field,
    edge_collision,
    lever_arms,
    rasterize,
    signed_distance,
    spheres_hit,
    swept_margin,
)
from blindjax.world.scenes import common

APPROACH = np.array([1.0, 0.0, 0.0])
N_WAYPOINTS = 40        # witness configurations (about 3 cm apart along the flange polyline)
WITNESS_SAMPLES = 32    # edge_collision samples per witness edge (travel <= voxel / 2 is checked)
GOAL_ITERS, STEP_ITERS = 100, 20
MAX_JOINT_STEP = 0.3    # rad between neighbouring witness configurations
DIRECT_SAMPLES = 24     # samples of the straight joint path q_start -> q_goal given to populate
BLOCKED_SAMPLES = 128   # samples of that path in the require_blocked test
# Attempts per seed before sample_seeds gives up. The hardest calibration setting accepts 8 % of
# attempts (pipes, clearance 0, 8 blockers of 12 points): 32 attempts left one seed in 16 without
# a scene, 512 one in 1e19.
MAX_ATTEMPTS = 512
MIN_BATCH = 4           # smallest jitted batch (sample_one runs 4 attempts of its seed at once)
MAX_CALLS_IN_FLIGHT = 8  # generator calls dispatched per round (each holds its grids on the device)
DEVICE_FIELDS = ("occ",)  # generator outputs kept on the device (the grids: ~0.2 MB per attempt)

# IK branch seeds (UR10e, flange at the cabinet's centre, approach +x). With the cabinet below
# the shoulder the arm enters with the elbow below the shoulder-wrist line and the forearm
# horizontal through the opening (elbow-up configurations drive the forearm down through the
# counter). Shoulder q1 ~ pi keeps the forearm on the -y side of the wrist (use for targets at
# y >= 0), q1 ~ 0 on the +y side; "above"/"below" is where wrist 1 sits relative to the flange.
FAMILY_SEEDS = np.array([
    [2.93, 1.09, -1.40, 0.31, 1.36, -2.63],   # 0: q1 ~ pi, wrist 1 above the flange
    [2.93, 1.14, -1.04, 3.05, -1.36, 1.84],   # 1: q1 ~ pi, wrist 1 below
    [0.21, 2.05, 1.40, 2.83, -1.36, 1.91],    # 2: q1 ~ 0,  wrist 1 above
    [0.21, 2.00, 1.04, 0.09, 1.36, -1.67],    # 3: q1 ~ 0,  wrist 1 below
], np.float32)


def family_index(target_y, wrist_above) -> jax.Array:
    """Branch for a target: forearm towards the cabinet's centre, wrist 1 above or below."""
    return (jnp.where(target_y >= 0.0, 0, 2) + jnp.where(wrist_above, 0, 1)).astype(jnp.int32)


def polyline_points(waypoints: jax.Array, m: int) -> jax.Array:
    """(W, 3) corners -> (m, 3) points evenly spaced by arc length (ends included)."""
    seg = jnp.linalg.norm(waypoints[1:] - waypoints[:-1], axis=-1)
    cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(seg)])
    s = jnp.linspace(0.0, cum[-1], m)
    k = jnp.clip(jnp.searchsorted(cum, s, side="right") - 1, 0, seg.shape[0] - 1)
    t = jnp.clip((s - cum[k]) / jnp.maximum(seg[k], 1e-9), 0.0, 1.0)
    return waypoints[k] + t[:, None] * (waypoints[k + 1] - waypoints[k])


def ik_chain(robot, points: jax.Array, seed: jax.Array):
    """Witness configurations (m, 6) for flange points (m, 3), solved goal-first.

    Returns (q (m, 6), position errors (m,), axis errors (m,)).
    """
    axis = jnp.asarray(APPROACH, jnp.float32)

    def solve(p, q0, iters):
        q, ep, ea = robot_lib.ik_candidates(robot, p, axis, q0[None], iters=iters)
        return q[0], ep[0], ea[0]

    q_goal, ep_goal, ea_goal = solve(points[-1], seed, GOAL_ITERS)

    def step(q, p):
        out = solve(p, q, STEP_ITERS)
        return out[0], out

    _, (qs, eps, eas) = jax.lax.scan(step, q_goal, points[:-1][::-1])
    q_start, ep_start, ea_start = solve(points[0], qs[-1], GOAL_ITERS)
    qs = jnp.concatenate([q_start[None], qs[::-1][1:], q_goal[None]])
    eps = jnp.concatenate([ep_start[None], eps[::-1][1:], ep_goal[None]])
    eas = jnp.concatenate([ea_start[None], eas[::-1][1:], ea_goal[None]])
    return qs, eps, eas


def witness_spheres(robot, q: jax.Array, first_link: int = 3) -> jax.Array:
    """(P, 4) collision spheres of links >= first_link at the witness configurations and their
    midpoints. The base, shoulder and upper arm (links 0-2) stay in front of the cabinet
    (the elbow is at x < 0.45 m), so by default (first_link 3, `clearance_from_link`) obstacle
    placement only keeps the forearm and wrists clear."""
    mid = 0.5 * (q[1:] + q[:-1])
    s = robot_lib.link_spheres(robot, jnp.concatenate([q, mid]))
    keep = np.flatnonzero(np.asarray(robot.sphere_link) >= first_link)
    return s[:, keep].reshape(-1, 4)


def _chain_ok(robot, q, eps, eas, seed, lever):
    dq = jnp.abs(q[1:] - q[:-1])
    travel = jnp.max(jnp.matmul(dq, lever, precision="highest"), axis=-1)                       # (m - 1,) bound per edge
    samples_needed = jnp.ceil(2.0 * travel / common.CABINET.voxel_size)
    same_branch = (jnp.sign(q[-1, 2]) == jnp.sign(seed[2])) & (jnp.sign(q[-1, 4]) ==
                                                                jnp.sign(seed[4]))
    inside = jnp.all((q >= robot.q_min) & (q <= robot.q_max))
    return (jnp.all(eps[1:-1] < 3e-3) & jnp.all(eas[1:-1] < 2e-2) & (eps[0] < 1e-3)
            & (eas[0] < 1e-2) & (eps[-1] < 1e-3) & (eas[-1] < 1e-2)
            & jnp.all(dq.max(axis=-1) < MAX_JOINT_STEP)
            & jnp.all(samples_needed <= WITNESS_SAMPLES) & same_branch & inside)


def _verify(grid, robot, wall_df, occ, q):
    """Contract collision tests on the rasterized ground truth.

    Returns (clear, blocked): q_start, q_goal and every witness edge are collision-free; some
    sample of the straight joint path q_start -> q_goal hits the occupancy but not the walls
    alone (it runs into an obstacle).
    """
    df = distance_field(grid, occ)
    ends = robot_lib.link_spheres(robot, jnp.stack([q[0], q[-1]]))
    hit_ends = jnp.any(spheres_hit(grid, df, ends))
    hit_edges, _ = edge_collision(grid, df, robot, q[:-1], q[1:], n_samples=WITNESS_SAMPLES)
    t = jnp.linspace(0.0, 1.0, BLOCKED_SAMPLES)[:, None]
    straight = robot_lib.link_spheres(robot, (1.0 - t) * q[0] + t * q[-1])
    m = swept_margin(grid)
    hit_any = jnp.any(spheres_hit(grid, df, straight, m), axis=-1)
    hit_walls = jnp.any(spheres_hit(grid, wall_df, straight, m), axis=-1)
    return ~hit_ends & ~jnp.any(hit_edges), jnp.any(hit_any & ~hit_walls)


def _rasterizer(domain: common.Domain):
    """Exact `rasterize(grid, walls + variable)` (same signed distances at the same centres):
    the walls' occupancy is computed once; variable primitives only touch `raster_window`."""
    grid = domain.grid()
    wall_occ = np.asarray(rasterize(grid, domain.walls))
    lo, hi = common.raster_window(domain.cabinet)
    window = tuple(slice(a, b) for a, b in zip(lo, hi))
    centres = np.asarray(grid.centers())[window]
    origin = np.asarray(grid.origin, np.float64)
    box_lo = origin + np.asarray(lo) * grid.voxel_size
    box_hi = origin + np.asarray(hi) * grid.voxel_size
    half = 0.5 * grid.voxel_size

    def raster(var):
        d = signed_distance(var, jnp.asarray(centres))
        occ_w = jnp.any(d <= half, axis=-1)
        occ = jnp.asarray(wall_occ)
        occ = occ.at[window].set(occ[window] | occ_w)
        a, b = common.aabb(var)
        inside = jnp.all((a > box_lo + 1e-4) & (b < box_hi - 1e-4), axis=-1)
        return occ, jnp.all(inside | ~var.valid)

    return raster


def _generate(domain: common.Domain, config, lever: np.ndarray, raster, wall_df: np.ndarray,
              seeds: jax.Array, attempts: jax.Array, verify_batch: int, verify: bool = True):
    robot = robot_lib.ur10e()
    grid = domain.grid()
    wall_df = jnp.asarray(wall_df)
    front = float(domain.cabinet.wall_centres[0][0] - domain.cabinet.wall_half)
    lever = jnp.asarray(lever, jnp.float32)                      # (6, S)
    walls = domain.walls
    wall_labels = jnp.asarray(domain.wall_labels, jnp.int32)
    family_seeds = jnp.asarray(FAMILY_SEEDS)

    def build(seed, attempt):
        key = jax.random.fold_in(jax.random.key(seed), attempt)
        k_layout, k_populate = jax.random.split(key)
        layout = domain.layout(k_layout, config)
        q_seed = family_seeds[layout["family"]]
        points = polyline_points(layout["waypoints"], N_WAYPOINTS)
        q, eps, eas = ik_chain(robot, points, q_seed)
        ok = _chain_ok(robot, q, eps, eas, q_seed, lever)
        # links 0-2 must stay in front of the cabinet (witness_spheres leaves them out by default)
        upper = robot_lib.link_spheres(robot, q)[:, np.asarray(robot.sphere_link) < 3]
        ok &= jnp.all(upper[..., 0] + upper[..., 3] < front - config.clearance)
        t = jnp.linspace(0.0, 1.0, DIRECT_SAMPLES)[:, None]
        straight = robot_lib.link_spheres(robot, (1.0 - t) * q[0] + t * q[-1])
        layout = {**layout, "direct_spheres": straight.reshape(-1, 4)}
        spheres = witness_spheres(robot, q, config.clearance_from_link)
        var, var_label, ok_pop = domain.populate(k_populate, layout, spheres, config)
        prims = common.cat(walls, var)
        label = jnp.concatenate([wall_labels, var_label])
        occ, in_window = raster(var)
        ok_pop = ok_pop & in_window & layout.get("ok", True)
        return {"kind": prims.kind, "pose": prims.pose, "size": prims.size,
                "valid": prims.valid, "label": label, "occ": occ, "q": q, "target": points[-1],
                "ok_chain": ok, "ok_populate": ok_pop, "ok": ok & ok_pop}

    out = jax.vmap(build)(seeds, attempts)
    if not verify:  # geometry and rasterization only (timing)
        return out
    clear, blocked = jax.lax.map(lambda a: _verify(grid, robot, wall_df, *a),
                                 (out["occ"], out["q"]), batch_size=verify_batch)
    out["ok_clear"] = clear
    out["blocked"] = blocked
    out["ok"] = out["ok"] & clear & (blocked | (not domain.require_blocked))
    return out


@functools.cache
def _compiled(name: str, domain_id: int, config, verify_batch: int, verify: bool = True):
    domain = common.get_domain(name)
    lever = lever_arms(robot_lib.ur10e())
    grid = domain.grid()
    wall_df = np.asarray(distance_field(grid, rasterize(grid, domain.walls)))
    return jax.jit(functools.partial(_generate, domain, config, lever, _rasterizer(domain),
                                     wall_df, verify_batch=verify_batch, verify=verify))


def benchmark(domain: str, n: int, batch_size: int = 64, seed: int = 0,
              config=None) -> dict[str, float]:
    """Timings on the current JAX device (seconds, rates per second), after compilation.

    geometry_per_s: attempts/s of layout + IK chain + obstacle placement + rasterization;
    attempts_per_s: the same plus the distance field and the collision/blocked checks;
    scenes_per_s: accepted scenes/s of `sample` (retries included); acceptance: their ratio.
    """
    dom = common.get_domain(domain)
    config = dom.config_of(config)
    bs = int(batch_size)
    seeds = jnp.arange(seed, seed + bs, dtype=jnp.uint32)
    attempts = jnp.zeros(bs, jnp.int32)
    out = {}
    for key, verify in (("geometry", False), ("attempts", True)):
        fn = _compiled(dom.name, id(dom), config, _verify_batch(bs), verify)
        t0 = time.perf_counter()
        jax.block_until_ready(fn(seeds, attempts))
        out[f"compile_{key}_s"] = time.perf_counter() - t0
        reps = max(1, -(-n // bs))
        t0 = time.perf_counter()
        for r in range(reps):
            res = fn(seeds + jnp.uint32((r + 1) * bs), attempts)
        jax.block_until_ready(res)
        out[f"{key}_per_s"] = reps * bs / (time.perf_counter() - t0)
    stats: dict = {}
    sample_seeds(domain, np.arange(seed + 10**6, seed + 10**6 + n), config, batch_size=bs,
                 stats=stats)
    out["scenes_per_s"] = n / stats["seconds"]
    out["acceptance"] = n / stats["attempts"]
    return out


def call_size(n: int, batch_size: int) -> int:
    """Attempts per jitted call for n scenes: a power of two (one compilation each) of at least
    MIN_BATCH and about oversample() * n, at most batch_size. Spare slots hold further attempts
    of the pending seeds, so a request below the batch size needs fewer calls. Which scenes
    come out does not depend on it (a seed's first valid attempt is kept)."""
    want = max(MIN_BATCH, oversample() * n)
    return max(1, min(int(batch_size), 1 << (want - 1).bit_length()))


def oversample() -> int:
    """Attempts per pending scene in a round of `sample_seeds`: 4 on an accelerator, 1 on a CPU.

    25-45% of attempts are accepted (H100: 0.25 on 1024 pipes seeds), so one attempt per seed
    and round leaves a long tail of rounds, each a device-host round trip; a CPU pays for every
    attempt in proportion, so it keeps to one."""
    return 1 if jax.default_backend() == "cpu" else 4


def _verify_batch(batch_size: int) -> int:
    """Scenes per step of the distance-field map: its O(N^2) line passes hold about 50 MB per
    scene, so keep a few on a CPU and more on an accelerator."""
    return max(1, min(batch_size, 4 if jax.default_backend() == "cpu" else 128))


def default_batch_size() -> int:
    """Scenes per jitted generator call: 64 on a CPU, 1024 on an accelerator (a GPU only fills
    up with hundreds of scenes at once)."""
    return 64 if jax.default_backend() == "cpu" else 1024


def _check_batch_size(batch_size) -> int:
    if batch_size is None:
        return default_batch_size()
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or (
            batch_size < 1):
        raise ValueError(f"batch_size must be a positive integer or None, got {batch_size!r}")
    return int(batch_size)


def _check_n(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"n must be a positive integer, got {n!r}")  # noqa: TRY004
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    return int(n)


def _seeds_from_key(key, n: int) -> np.ndarray:
    try:
        bits = jax.random.bits(key, (n,), jnp.uint32)
    except (TypeError, ValueError) as e:
        raise ValueError(f"key must be a JAX PRNG key such as jax.random.key(0), got "
                         f"{type(key).__name__} {np.shape(key)}") from e
    return np.asarray(bits, np.uint32)


def sample_seeds(domain: str, seeds, config=None, *, batch_size: int | None = None,
                 max_attempts: int = MAX_ATTEMPTS, verbose: bool = False,
                 stats: dict | None = None) -> common.Scenes:
    """Scenes for explicit per-scene seeds (n,) uint32 (what `sample` draws from its key).

    config: the domain's settings (`get_domain(domain).config_class`), None = its defaults.
    `stats`, if a dict, receives "attempts" (generated candidates, retries included) and
    "seconds". RuntimeError if a seed yields no valid scene in `max_attempts` attempts.
    """
    dom = common.get_domain(domain)
    config = dom.config_of(config)
    seeds = np.asarray(seeds)
    if seeds.ndim != 1 or seeds.size < 1:
        raise ValueError(f"seeds must be a non-empty 1-D array, got shape {seeds.shape}")
    if not np.issubdtype(seeds.dtype, np.integer) or (seeds < 0).any() or (seeds >= 2**32).any():
        raise ValueError("seeds must be integers in [0, 2**32)")
    batch_size = _check_batch_size(batch_size)
    seeds = seeds.astype(np.uint32)
    n = len(seeds)
    bs = call_size(n, batch_size)
    fn = _compiled(dom.name, id(dom), config, _verify_batch(bs))
    next_attempt = np.zeros(n, np.int64)
    done = np.zeros(n, bool)
    results: dict[str, np.ndarray] = {}
    t0, tries = time.perf_counter(), 0
    while not done.all():
        pending = np.flatnonzero(~done)
        if next_attempt[pending].max() >= max_attempts:
            bad = pending[next_attempt[pending] >= max_attempts][0]
            raise RuntimeError(f"domain {dom.name!r}: seed {seeds[bad]} produced no valid "
                               f"scene in {max_attempts} attempts ({n - len(pending)} of {n} "
                               f"seeds succeeded so far); the settings may be too constrained "
                               f"to place a scene, or pass a larger max_attempts")
        # Fill whole batches: pending seeds in turn, each with its next attempts (a seed's
        # attempts keep their order, so the first valid one is the one kept). On an accelerator
        # each pending seed gets oversample() slots, and all the round's calls are dispatched
        # before the first result is read, so the device runs them back to back.
        n_calls = max(-(-len(pending) // bs),
                      min(-(-len(pending) * oversample() // bs), MAX_CALLS_IN_FLIGHT))
        total = n_calls * bs
        slot_seed = np.resize(pending, total)
        slot_attempt = next_attempt[slot_seed] + np.arange(total) // len(pending)
        calls = []
        for c in range(0, total, bs):
            idx, att = slot_seed[c:c + bs], slot_attempt[c:c + bs]
            calls.append((idx, att, fn(jnp.asarray(seeds[idx]),
                                       jnp.asarray(att.astype(np.int32)))))
        for idx, att, out in calls:
            m = len(idx)
            # Only the small outputs cross to the host; the accepted rows of the grids are
            # scattered into the result on the device (a fixed-shape scatter: one compilation),
            # so the grids of rejected attempts never leave it.
            host = jax.device_get({k: v for k, v in out.items() if k not in DEVICE_FIELDS})
            tries += m
            taken = []
            for j in range(m):  # attempts of a seed are in increasing order: keep the first ok
                i = idx[j]
                if done[i] or att[j] != next_attempt[i]:
                    continue
                if host["ok"][j]:
                    taken.append(j)
                    done[i] = True
                else:
                    next_attempt[i] += 1
            if taken:
                for field, value in host.items():
                    if field not in results:
                        results[field] = np.zeros((n,) + value.shape[1:], value.dtype)
                    results[field][idx[taken]] = value[taken]
                for field in DEVICE_FIELDS:
                    results[field] = _place_rows(results.get(field), out[field], idx[taken],
                                                 np.asarray(taken), n)
    dt = time.perf_counter() - t0
    if stats is not None:
        stats.update(attempts=tries, seconds=dt)
    if verbose:
        print(f"{dom.name}: {n} scenes from {tries} attempts in {dt:.2f} s")
    return _assemble(dom, config, seeds, results)


def _place_rows(acc, value, dst, src, n: int):
    """acc (n, ...) on the device with acc[dst] = value[src]; acc None starts from zeros."""
    if acc is None:
        acc = jnp.zeros((n,) + value.shape[1:], value.dtype)
    m = value.shape[0]
    dst_pad = np.full(m, n, np.int32)  # index n is out of bounds: those rows are dropped
    dst_pad[:len(dst)] = dst
    src_pad = np.zeros(m, np.int32)
    src_pad[:len(src)] = src
    return _scatter_rows(acc, value, dst_pad, src_pad)


@functools.partial(jax.jit, donate_argnums=0)
def _scatter_rows(acc, value, dst, src):
    return acc.at[dst].set(value[src], mode="drop")


def _assemble(dom: common.Domain, config, seeds: np.ndarray, r: dict) -> common.Scenes:
    grid = dom.grid()
    cab = dom.cabinet
    occ = r["occ"]
    mask = np.zeros(grid.shape, bool)
    mask[tuple(slice(o, o + s) for o, s in zip(cab.unknown_offset, cab.unknown_shape))] = True
    q = r["q"]
    n = len(seeds)
    return common.Scenes(
        grid=grid,
        primitives=Primitives(jnp.asarray(r["kind"]), jnp.asarray(r["pose"]),
                              jnp.asarray(r["size"]), jnp.asarray(r["valid"])),
        label=jnp.asarray(r["label"]),
        occupancy=jnp.asarray(occ),
        known_occupancy=occ & ~jnp.asarray(mask),
        q_start=jnp.asarray(q[:, 0]),
        q_goal=jnp.asarray(q[:, -1]),
        target_pos=jnp.asarray(r["target"]),
        target_axis=jnp.asarray(np.broadcast_to(APPROACH, (n, 3)), jnp.float32),
        witness=jnp.asarray(q),
        seeds=jnp.asarray(seeds),
        domain=dom.name,
        unknown_offset=tuple(int(v) for v in cab.unknown_offset),
        unknown_shape=tuple(int(v) for v in cab.unknown_shape),
        config=config,
    )


def sample(domain: str, key, n: int, config=None, *,
           batch_size: int | None = None) -> common.Scenes:
    """n scenes of `domain` ("pipes", "shelf", ... see `domain_names()`) from a PRNG key.

    config: the domain's settings (e.g. `PipesConfig(clearance=0.02)` or
    `preset("pipes", "v1")`), None = its defaults. The same key and settings give the same
    scenes. Scene i is generated from `seeds[i]` and the settings alone
    (`sample_one(domain, scenes.seeds[i], config)` reproduces it). `batch_size` scenes are
    generated per jitted call (one compilation per domain, settings and batch size; None =
    `default_batch_size()`).
    """
    common.get_domain(domain).config_of(config)
    n = _check_n(n)
    return sample_seeds(domain, _seeds_from_key(key, n), config, batch_size=batch_size)


def sample_one(domain: str, seed: int, config=None) -> common.Scenes:
    """The scene of `domain` with per-scene seed `seed` and settings `config` (None = the
    defaults), a batch of n = 1."""
    common.get_domain(domain).config_of(config)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not (
            0 <= int(seed) < 2**32):
        raise ValueError(f"seed must be an integer in [0, 2**32), got {seed!r}")
    return sample_seeds(domain, np.array([int(seed)], np.uint32), config)
