"""Test-only reference: plain heapq Weighted A* over the same lattice, and a toy edge cost.

`toy_cost` (JAX) and `toy_cost_np` (numpy) are bitwise twins: a deterministic uint32 hash of
(z_from, action, seed) gives each edge a cost c_dist * (1 + k / 128), k in [0, 256), a fraction
`wall_permille / 1000` of edges are walls (inf), a fraction `block_permille / 1000` of vertices
are blocked (every edge into them is inf), and `wall_goal` walls off the goal.
"""

from __future__ import annotations

import heapq
import itertools

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

_OFFSET = 1024  # keeps test coordinates non-negative before the uint32 cast


@flax.struct.dataclass(frozen=True)
class ToyCost:
    """Per-scene toy cost data.

    Fields:
      resolution: (D,) float32 lattice resolution (c_dist of action a is resolution[a // 2]).
      z_goal: (D,) int32 goal vertex (walled off when wall_goal).
      seed: () uint32 hash seed.
      wall_permille: () int32 per-mille of edges that are walls.
      block_permille: () int32 per-mille of blocked vertices (never the start).
      wall_goal: () bool every edge into the goal is a wall.
    """

    resolution: jax.Array
    z_goal: jax.Array
    seed: jax.Array
    wall_permille: jax.Array
    block_permille: jax.Array
    wall_goal: jax.Array


def make_cost(resolution, z_goal, seed, wall_permille=0, block_permille=0, wall_goal=False):
    return ToyCost(jnp.asarray(resolution, jnp.float32), jnp.asarray(z_goal, jnp.int32),
                   jnp.asarray(seed, jnp.uint32), jnp.asarray(wall_permille, jnp.int32),
                   jnp.asarray(block_permille, jnp.int32), jnp.asarray(wall_goal, bool))


def _delta(dim):
    d = np.zeros((2 * dim, dim), np.int32)
    for a in range(2 * dim):
        d[a, a // 2] = 1 if a % 2 == 0 else -1
    return d


def _hash(xp, z, extra, seed):
    """uint32 hash of (..., D) int z, (...,) extra and seed; xp is numpy or jax.numpy."""
    u32 = xp.uint32
    h = xp.zeros(z.shape[:-1], u32) ^ seed.astype(u32)
    cols = [z[..., c] for c in range(z.shape[-1])] + [extra]
    for col in cols:
        h = (h ^ (col + _OFFSET).astype(u32)) * np.uint32(0x01000193)
        h = h ^ (h >> np.uint32(15))
    h = h * np.uint32(0x2C1B3C6D)
    h = h ^ (h >> np.uint32(12))
    h = h * np.uint32(0x297A2D39)
    return h ^ (h >> np.uint32(15))


def _cost(xp, data, z_from, action):
    dim = z_from.shape[-1]
    z_to = z_from + xp.asarray(_delta(dim))[action]
    he = _hash(xp, z_from, action, data.seed)
    factor = (he & np.uint32(255)).astype(xp.float32) / np.float32(128) + np.float32(1)
    cost = data.resolution[action // 2] * factor
    wall = (he >> np.uint32(8)) % np.uint32(1000) < data.wall_permille.astype(xp.uint32)
    hv = _hash(xp, z_to, xp.zeros(action.shape, xp.int32), data.seed ^ np.uint32(0xABCD))
    is_start = xp.all(z_to == 0, axis=-1)
    is_goal = xp.all(z_to == data.z_goal, axis=-1)
    blocked = (hv % np.uint32(1000) < data.block_permille.astype(xp.uint32)) & ~is_start & ~is_goal
    blocked = blocked | (is_goal & data.wall_goal)
    return xp.where(wall | blocked, xp.float32(np.inf), cost).astype(xp.float32)


def toy_cost(data: ToyCost, q_from, q_to, z_from, action):
    """The edge_cost_fn of the tests (JAX)."""
    del q_from, q_to
    return _cost(jnp, data, z_from, action)


def toy_cost_np(data: ToyCost, z_from, action) -> np.ndarray:
    """Numpy twin of toy_cost (same float32 bits); data fields may be jax or numpy arrays."""
    d = ToyCost(*(np.asarray(getattr(data, f)) for f in
                  ("resolution", "z_goal", "seed", "wall_permille", "block_permille",
                   "wall_goal")))
    with np.errstate(over="ignore"):
        return _cost(np, d, np.asarray(z_from, np.int32), np.asarray(action, np.int32))


def weighted_astar_ref(z_min, z_max, z_goal, resolution, cost_np, eps=1.0, max_expansions=None):
    """Textbook WA* with re-opening; stops when the goal is popped.

    cost_np(z_from (K, D) int32, action (K,) int32) -> (K,) float32 costs (inf = pruned).
    g accumulates in float32 like the JAX search. Returns (cost, path [tuple z], expansions);
    cost = inf and path = [] when the goal is unreachable.
    """
    z_min = np.asarray(z_min, np.int64)
    z_max = np.asarray(z_max, np.int64)
    goal = tuple(int(v) for v in z_goal)
    res = np.asarray(resolution, np.float64)
    dim = len(goal)
    delta = _delta(dim)
    actions = np.arange(2 * dim, dtype=np.int32)

    def h(z):
        return float(np.linalg.norm(res * (np.asarray(z) - np.asarray(goal))))

    start = (0,) * dim
    g = {start: np.float32(0.0)}
    parent = {start: None}
    tie = itertools.count()
    heap = [(eps * h(start), next(tie), start)]
    expansions = 0
    while heap:
        f, _, z = heapq.heappop(heap)
        if f != float(g[z]) + eps * h(z):
            continue  # stale entry
        if z == goal:
            path = []
            while z is not None:
                path.append(z)
                z = parent[z]
            return float(g[goal]), path[::-1], expansions
        expansions += 1
        if max_expansions is not None and expansions > max_expansions:
            break
        zf = np.tile(np.asarray(z, np.int32), (2 * dim, 1))
        costs = cost_np(zf, actions)
        for a in range(2 * dim):
            nxt = np.asarray(z) + delta[a]
            if np.any(nxt < z_min) or np.any(nxt > z_max) or not np.isfinite(costs[a]):
                continue
            nz = tuple(int(v) for v in nxt)
            gn = np.float32(g[z] + costs[a])
            if gn < g.get(nz, np.float32(np.inf)):
                g[nz] = gn
                parent[nz] = z
                heapq.heappush(heap, (float(gn) + eps * h(nz), next(tie), nz))
    return float("inf"), [], expansions


def reachable(z_min, z_max, cost_np):
    """Number of vertices reachable from the start (breadth-first)."""
    z_min = np.asarray(z_min)
    z_max = np.asarray(z_max)
    dim = len(z_min)
    delta = _delta(dim)
    actions = np.arange(2 * dim, dtype=np.int32)
    seen = {(0,) * dim}
    frontier = [(0,) * dim]
    while frontier:
        z = frontier.pop()
        costs = cost_np(np.tile(np.asarray(z, np.int32), (2 * dim, 1)), actions)
        for a in range(2 * dim):
            nxt = np.asarray(z) + delta[a]
            if np.any(nxt < z_min) or np.any(nxt > z_max) or not np.isfinite(costs[a]):
                continue
            nz = tuple(int(v) for v in nxt)
            if nz not in seen:
                seen.add(nz)
                frontier.append(nz)
    return len(seen)
