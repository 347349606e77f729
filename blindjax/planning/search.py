"""Batched Weighted A* over a `Lattice`, in pure JAX, vmapped over scenes.

Each step of a scene pops the P open nodes of lowest f = g + eps * h, expands all 2D successors
at once (M = P * 2D rows), calls `edge_cost_fn(cost_data, q_from (M, D), q_to (M, D),
z_from (M, D), action (M,)) -> (M,)` exactly once, finds or inserts the successors in the
scene's hash table and relaxes them, re-opening closed nodes whose g improves. Copies of one
vertex within a step (reached from several popped nodes) are resolved without a sort: the hash
probe gives all copies one slot, and scatter-mins pick the copy of lowest g (then lowest row),
so g, parent and edge cost come from one edge.

Termination and the bound. With h admissible (edge costs >= c_dist = ||q' - q|| make the
joint-space distance admissible and consistent) a scene stops as FOUND when the best goal cost
found, g_goal, satisfies `g_goal <= min_{n open} f(n)`. Then `g_goal <= eps * C*` (C* the optimal
cost in the lattice): the first node n of an optimal path that is not closed with its optimal g
is open with g(n) = g*(n), so min f <= g*(n) + eps * h(n) <= eps * (g*(n) + h(n)) <= eps * C*.
This holds for any pop order, so popping P nodes per step keeps WA*'s eps-suboptimality; eps = 1
returns an optimal path. Open empty and no goal: NO_PATH, proven for the whole lattice as long as
the capacity was not exhausted (that status is CAPACITY). Successors with g + h >= g_goal are
dropped (they cannot lead to a cheaper goal), which keeps the open set and the capacity small.

Open-list selection. The open f values live in `f_open (N,)` (inf = not open) with the minimum
of each block of K consecutive nodes in `block_min (N / K,)`. The P best open nodes lie in the P
blocks of smallest minimum, so a step takes top_k over N / K block minima, gathers those P
blocks (P * K values) and takes top_k over them: exact top-P in O(N / K + P * K) work, with K a
power of two near sqrt(N / P) (N = 2^17, P = 256: ~12k values instead of 131k). Popped blocks'
minima are recomputed from the gathered rows; relaxations only lower f, so a scatter-min keeps
the block minima exact. Nodes are appended densely (node i is the i-th vertex reached).

Batching. `SearchState` is one scene; `run_chunk` also takes a state with a leading batch axis
(B scenes) and then runs its `lax.while_loop` (and the hash-probe loop) with a predicate reduced
over the batch: a vmapped while_loop would mask every carried array of every lane each
iteration (measured 27x slower on CPU for a 2^18 carry). Finished lanes are frozen by masking
their scatters. Everything works under `jax.vmap` too, only slower for that reason.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable
from typing import Any

import flax.struct
import jax
import jax.numpy as jnp
import numpy as np

from blindjax import errors
from blindjax.errors import config_error
from blindjax.planning import hashtable
from blindjax.planning import lattice as lat
from blindjax.planning.lattice import Lattice

RUNNING, FOUND, NO_PATH, TIMEOUT, CAPACITY, BUDGET = 0, 1, 2, 3, 4, 5
STATUS_NAMES = {RUNNING: "RUNNING", FOUND: "FOUND", NO_PATH: "NO_PATH", TIMEOUT: "TIMEOUT",
                CAPACITY: "CAPACITY", BUDGET: "BUDGET"}

_NO_ROW = np.int32(np.iinfo(np.int32).max)

EdgeCostFn = Callable[[Any, jax.Array, jax.Array, jax.Array, jax.Array], jax.Array]
HeuristicFn = Callable[[Any, jax.Array, jax.Array], jax.Array]
NO_BUDGET = 2 ** 31 - 1


@dataclasses.dataclass(frozen=True)
class SearchSettings:
    """The settings of a plan call, the one home of their defaults (`LoopConfig.search`; in
    conf/ the `loop.` keys of the same names, `timeout_s` and `max_expansions` being
    `loop.plan_timeout_s` and `loop.plan_max_expansions`).

    eps: WA* heuristic weight (>= 1; the paper does not give it; 2 trades cost for speed).
    pop_batch: nodes popped and expanded per search step and scene (256+ on a GPU).
    capacity: node-table slots per scene, a power of two; a full table ends the search
      (CAPACITY). A batched pop adds up to pop_batch * 2D nodes per step and advances about
      one edge: 2^16 suits pop_batch 64, pop_batch 256 needs 2^19.
    path_max: longest path (vertices) a plan returns.
    timeout_s: wall-clock limit of one plan call (paper: 5 s).
    max_expansions: a deterministic budget of expanded nodes per plan call and scene (BUDGET
      when spent); None = the wall clock alone.
    compact_to: once at most this many scenes of a batched plan still run they continue in a
      batch of this size (`plan`); 0 = off.
    """

    eps: float = 2.0
    pop_batch: int = 64
    capacity: int = 2 ** 16
    path_max: int = 512
    timeout_s: float = 5.0
    max_expansions: int | None = None
    compact_to: int = 8

    def __post_init__(self):
        if not (self.eps >= 1 and math.isfinite(self.eps)):
            raise config_error("eps", self.eps, "finite and >= 1 (the WA* weight)")
        if isinstance(self.pop_batch, bool) or self.pop_batch < 1:
            raise config_error("pop_batch", self.pop_batch, ">= 1")
        if self.capacity < 1 or self.capacity & (self.capacity - 1):
            raise config_error("capacity", self.capacity, "a power of two")
        if self.capacity < self.pop_batch:
            raise config_error("capacity", self.capacity, f">= pop_batch ({self.pop_batch})")
        if self.path_max < 2:
            raise config_error("path_max", self.path_max, ">= 2")
        if not (self.timeout_s > 0 and math.isfinite(self.timeout_s)):
            raise config_error("timeout_s", self.timeout_s, "finite and > 0")
        if self.max_expansions is not None and not 1 <= self.max_expansions < NO_BUDGET:
            raise config_error("max_expansions", self.max_expansions,
                               "a positive int below 2^31 - 1, or null (no budget)")
        if isinstance(self.compact_to, bool) or self.compact_to < 0:
            raise config_error("compact_to", self.compact_to, ">= 0 (0 = off)")


SETTINGS_FIELDS = tuple(f.name for f in dataclasses.fields(SearchSettings))


def _settings(settings: SearchSettings | None, eps, overrides: dict):
    """(settings with the overrides of its fields applied, the other overrides: SearchConfig
    fields), eps None meaning the settings'."""
    mine = {k: overrides.pop(k) for k in list(overrides) if k in SETTINGS_FIELDS}
    if isinstance(eps, (int, float, np.integer, np.floating)):  # traced or (B,): checked later
        mine["eps"] = float(eps)
    try:
        settings = dataclasses.replace(settings or SearchSettings(), **mine)
    except errors.ConfigError as e:
        raise ValueError(f"{e.field} must be {e.need}, got {e.value!r}") from e
    return settings, settings.eps if eps is None else eps, overrides


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """Static search configuration (hashable; one compilation per distinct config and shapes).

    Fields:
      edge_cost_fn: (cost_data, q_from (M,D), q_to (M,D), z_from (M,D), action (M,)) -> (M,)
        cost >= c_dist of each edge, inf = pruned. Rows whose successor does not exist (or whose
        popped node is padding) are passed as q_to = q_from and their output is ignored; NaN or
        <= 0 outputs are counted in `bad_costs` and pruned.
      heuristic_fn: optional (cost_data, q (M,D), z (M,D)) -> (M,); h = max(distance, it).
        It must be admissible for the eps bound (consistent to avoid re-expansions).
      pop_batch: P nodes popped per step.
      capacity: N nodes per scene (power of two, >= P * 2D).
      table_factor: hash slots per node (power of two; 2 gives load <= 0.5).
      block_size: K nodes per open-list block (power of two; 0 = about sqrt(N / P)).
      window: slots read per key per hash-probe round.
    """

    edge_cost_fn: EdgeCostFn
    heuristic_fn: HeuristicFn | None
    pop_batch: int
    capacity: int
    table_factor: int = 2
    block_size: int = 0
    window: int = 8

    def __post_init__(self):
        def pow2(name, v):
            if not isinstance(v, (int, np.integer)) or v < 1 or v & (v - 1):
                raise ValueError(f"{name} must be a positive power of two, got {v}")
        if not callable(self.edge_cost_fn):
            raise ValueError(f"edge_cost_fn must be callable, got {self.edge_cost_fn!r}")
        if self.heuristic_fn is not None and not callable(self.heuristic_fn):
            raise ValueError(f"heuristic_fn must be callable or None, got {self.heuristic_fn!r}")
        pow2("capacity", self.capacity)
        pow2("table_factor", self.table_factor)
        if self.table_factor < 2:
            raise ValueError(f"table_factor must be >= 2, got {self.table_factor}")
        if not isinstance(self.pop_batch, (int, np.integer)) or not 1 <= self.pop_batch:
            raise ValueError(f"pop_batch must be a positive int, got {self.pop_batch}")
        if self.pop_batch > self.capacity:
            raise ValueError(f"pop_batch={self.pop_batch} exceeds capacity={self.capacity}")
        if self.block_size:
            pow2("block_size", self.block_size)
            if self.capacity // self.block_size < self.pop_batch:
                raise ValueError(f"block_size={self.block_size} leaves fewer than pop_batch="
                                 f"{self.pop_batch} blocks of capacity={self.capacity}")
        if not isinstance(self.window, (int, np.integer)) or self.window < 1:
            raise ValueError(f"window must be a positive int, got {self.window}")

    @property
    def block(self) -> int:
        """K, the open-list block size actually used."""
        if self.block_size:
            return self.block_size
        k = 2 ** max(0, round(math.log2(math.sqrt(self.capacity / self.pop_batch))))
        return int(min(k, self.capacity // self.pop_batch))

    @property
    def table_size(self) -> int:
        """Hash slots per scene."""
        return self.capacity * self.table_factor


@flax.struct.dataclass(frozen=True)
class SearchState:
    """One scene's search (run_chunk also accepts a leading batch axis B on every leaf).

    Fields:
      lattice: Lattice, (D,) fields.
      cost_data: the scene's pytree for edge_cost_fn / heuristic_fn.
      z_goal: (D,) int32 goal vertex.
      eps: () float32 heuristic weight >= 1.
      max_steps: () int32 steps before TIMEOUT.
      max_expansions: () int32 expansions before BUDGET (a deterministic budget: the check
        runs before each step, so a search stops within pop_batch - 1 nodes past it).
      table: HashTable, (N * table_factor,) fields: packed z -> node index.
      node_key0, node_key1: (N,) uint32 packed z - z_min of each node.
      g: (N,) float32 best cost found from the start.
      parent: (N,) int32 node index of the predecessor, -1 for the start.
      edge_cost: (N,) float32 cost of the edge parent -> node (0 for the start).
      winner: (N,) int32 scratch for picking one row per relaxed node, _NO_ROW between steps.
      f_open: (N,) float32 g + eps * h of open nodes, inf for closed, goal or unused nodes.
      block_min: (N / K,) float32 minimum of f_open over each block of K nodes.
      n_nodes: () int32 nodes used.
      goal_node: () int32 node of the goal vertex, -1 until reached.
      g_goal: () float32 best goal cost found, inf until reached.
      min_f: () float32 min f over open nodes at the last check (inf when open is empty).
      status: () int32 RUNNING, FOUND, NO_PATH, TIMEOUT (max_steps), CAPACITY or BUDGET.
      steps: () int32 steps run.
      expansions: () int32 nodes popped and expanded.
      bad_costs: () int32 edge costs that were NaN, <= 0 or below c_dist (a cost-model bug).
      config: static SearchConfig.
    """

    lattice: Lattice
    cost_data: Any
    z_goal: jax.Array
    eps: jax.Array
    max_steps: jax.Array
    max_expansions: jax.Array
    table: hashtable.HashTable
    node_key0: jax.Array
    node_key1: jax.Array
    g: jax.Array
    parent: jax.Array
    edge_cost: jax.Array
    winner: jax.Array
    f_open: jax.Array
    block_min: jax.Array
    n_nodes: jax.Array
    goal_node: jax.Array
    g_goal: jax.Array
    min_f: jax.Array
    status: jax.Array
    steps: jax.Array
    expansions: jax.Array
    bad_costs: jax.Array
    config: SearchConfig = flax.struct.field(pytree_node=False)


@flax.struct.dataclass(frozen=True)
class PlanResult:
    """Search outcome per scene (leading batch axis B when the search was batched).

    Fields:
      status: () int32 FOUND, NO_PATH, TIMEOUT, CAPACITY or BUDGET (max_expansions spent;
        RUNNING never leaves `plan`).
      path: (L_max, D) int32 lattice vertices start..goal, padded with the goal (or zeros).
      path_len: () int32 vertices in the path (0: no goal reached).
      path_complete: () bool the whole path fitted in L_max.
      cost: () float32 the path's cost (sum of its edge costs, <= the search's g_goal); inf when
        no goal was reached. FOUND: cost <= eps * C*.
        TIMEOUT / CAPACITY may still carry the best (uncertified) path found.
      expansions: () int32 nodes expanded.
      steps: () int32 search steps run.
      n_nodes: () int32 nodes stored.
      bad_costs: () int32 NaN / non-positive / below-c_dist edge costs seen (should be 0).
      wall_s: () float32 host wall time (s) until the scene finished (plan only; nan otherwise).
    """

    status: jax.Array
    path: jax.Array
    path_len: jax.Array
    path_complete: jax.Array
    cost: jax.Array
    expansions: jax.Array
    steps: jax.Array
    n_nodes: jax.Array
    bad_costs: jax.Array
    wall_s: jax.Array


def _heuristic(config: SearchConfig, lattice: Lattice, cost_data, z_goal, z):
    """(h_dist, h) for (M, D) z: the joint distance and max(distance, heuristic_fn)."""
    h_dist = lat.distance(lattice, z, z_goal)
    if config.heuristic_fn is None:
        return h_dist, h_dist
    extra = config.heuristic_fn(cost_data, lat.vertex(lattice, z), z).astype(jnp.float32)
    return h_dist, jnp.maximum(h_dist, extra)




def init(config: SearchConfig, lattice: Lattice, cost_data, z_goal, eps=1.0,
         max_steps=2 ** 30, max_expansions=NO_BUDGET) -> SearchState:
    """Search state of one scene with the start (z = 0) open. Jittable and vmappable.

    z_goal: (D,) int goal vertex; eps: () heuristic weight (>= 1); max_steps: () step budget;
    max_expansions: () expansion budget (all traced: no recompilation when they change).
    """
    n = config.capacity
    dim = lattice.dim
    if config.pop_batch * 2 * dim > n:
        raise ValueError(f"capacity={n} must be >= pop_batch * 2D = {config.pop_batch * 2 * dim}")
    k = config.block
    z_goal = jnp.asarray(z_goal, jnp.int32)
    eps = jnp.asarray(eps, jnp.float32)
    z0 = jnp.zeros((1, dim), jnp.int32)
    k0, k1 = hashtable.pack(z0 - lattice.z_min)
    table = hashtable.empty(config.table_size)
    home = hashtable.hash_slot(k0, k1, config.table_size)
    table = hashtable.HashTable(table.key0.at[home].set(k0), table.key1.at[home].set(k1),
                                table.value.at[home].set(0))
    start_is_goal = jnp.all(z_goal == 0)
    _, h0 = _heuristic(config, lattice, cost_data, z_goal, z0)
    f0 = jnp.where(start_is_goal, jnp.inf, eps * h0[0])
    f_open = jnp.full((n,), jnp.inf, jnp.float32).at[0].set(f0)
    return SearchState(
        lattice=lattice, cost_data=cost_data, z_goal=z_goal, eps=eps,
        max_steps=jnp.asarray(max_steps, jnp.int32),
        max_expansions=jnp.asarray(max_expansions, jnp.int32), table=table,
        node_key0=jnp.zeros((n,), jnp.uint32).at[0].set(k0[0]),
        node_key1=jnp.zeros((n,), jnp.uint32).at[0].set(k1[0]),
        g=jnp.full((n,), jnp.inf, jnp.float32).at[0].set(0.0),
        parent=jnp.full((n,), -1, jnp.int32),
        edge_cost=jnp.zeros((n,), jnp.float32),
        winner=jnp.full((n,), _NO_ROW, jnp.int32),
        f_open=f_open,
        block_min=jnp.full((n // k,), jnp.inf, jnp.float32).at[0].set(f0),
        n_nodes=jnp.asarray(1, jnp.int32),
        goal_node=jnp.where(start_is_goal, 0, -1).astype(jnp.int32),
        g_goal=jnp.where(start_is_goal, 0.0, jnp.inf).astype(jnp.float32),
        min_f=f0.astype(jnp.float32),
        status=jnp.asarray(RUNNING, jnp.int32),
        steps=jnp.asarray(0, jnp.int32),
        expansions=jnp.asarray(0, jnp.int32),
        bad_costs=jnp.asarray(0, jnp.int32),
        config=config)


def _check(s: SearchState):
    """Termination test of one scene: (status, min_f, the P blocks of smallest minimum)."""
    # min_f by its own reduction: slicing top_k's values as well as its indices keeps XLA:CPU
    # from rewriting the top_k (sort + slice) into its TopK call (measured 10x slower).
    _, blocks = jax.lax.top_k(-s.block_min, s.config.pop_batch)
    min_f = jnp.min(s.block_min)
    found = (s.g_goal < jnp.inf) & (s.g_goal <= min_f)
    no_path = (min_f == jnp.inf) & (s.g_goal == jnp.inf)
    out_of_steps = s.steps >= s.max_steps
    spent = s.expansions >= s.max_expansions
    status = jnp.where(out_of_steps, TIMEOUT, RUNNING)
    status = jnp.where(found, FOUND, jnp.where(no_path, NO_PATH, jnp.where(spent, BUDGET, status)))
    status = jnp.where(s.status == RUNNING, status, s.status).astype(jnp.int32)
    return status, min_f, blocks


@flax.struct.dataclass(frozen=True)
class _Candidates:
    """One scene's successors of a step, (M,) each."""

    key0: jax.Array
    key1: jax.Array
    valid: jax.Array
    g: jax.Array
    cost: jax.Array
    f: jax.Array
    is_goal: jax.Array
    from_node: jax.Array


def _expand(s: SearchState):
    """Check termination, pop the P best open nodes and cost their 2D successors (one scene).

    Rows are popped-node-major: row p * 2D + a is action a from the p-th popped node. Rows of
    padding pops or of successors outside the lattice get q_to = q_from and are masked out.
    """
    cfg = s.config
    p, n, k = cfg.pop_batch, cfg.capacity, cfg.block
    nb = n // k
    la = s.lattice
    dim = la.dim
    n_act = 2 * dim
    status, min_f, blocks = _check(s)
    go = status == RUNNING
    rows = s.f_open.reshape(nb, k)[blocks].reshape(-1)
    neg, pos = jax.lax.top_k(-rows, p)
    pop_valid = go & (neg > -jnp.inf)
    pop_node = blocks[pos // k] * k + pos % k
    rows = rows.at[jnp.where(pop_valid, pos, p * k)].set(jnp.inf, mode="drop")
    block_min = s.block_min.at[jnp.where(go, blocks, nb)].set(rows.reshape(p, k).min(axis=1),
                                                               mode="drop")
    f_open = s.f_open.at[jnp.where(pop_valid, pop_node, n)].set(jnp.inf, mode="drop")

    src = jnp.where(pop_valid, pop_node, 0)
    z = hashtable.unpack(s.node_key0[src], s.node_key1[src], dim) + la.z_min
    z_from = jnp.repeat(z, n_act, axis=0)
    action = jnp.tile(jnp.arange(n_act, dtype=jnp.int32), p)
    z_to = lat.successor(z_from, action)
    valid = jnp.repeat(pop_valid, n_act) & lat.contains(la, z_to)
    z_to = jnp.where(valid[:, None], z_to, z_from)
    cost = cfg.edge_cost_fn(s.cost_data, lat.vertex(la, z_from), lat.vertex(la, z_to), z_from,
                            action)
    cost = jnp.asarray(cost, jnp.float32).reshape(z_from.shape[0])
    c_dist = lat.edge_length(la, action)
    bad = valid & ~(cost >= c_dist * (1.0 - 1e-5))
    usable = valid & (cost > 0) & (cost < jnp.inf)
    g_new = jnp.where(usable, jnp.repeat(s.g[src], n_act) + cost, jnp.inf)
    h_dist, h = _heuristic(cfg, la, s.cost_data, s.z_goal, z_to)
    is_goal = jnp.all(z_to == s.z_goal, axis=-1)
    usable = usable & (g_new + h_dist < s.g_goal)
    k0, k1 = hashtable.pack(z_to - la.z_min)
    cand = _Candidates(k0, k1, usable, g_new, cost, jnp.where(is_goal, jnp.inf, g_new + s.eps * h),
                       is_goal, jnp.repeat(src, n_act))
    s = s.replace(f_open=f_open, block_min=block_min, status=status, min_f=min_f,
                  steps=s.steps + go, expansions=s.expansions + jnp.sum(pop_valid),
                  bad_costs=s.bad_costs + jnp.sum(bad))
    return s, cand


def _relax(s: SearchState, c: _Candidates, slot):
    """Insert new nodes and lower g of improved ones (re-opening them), one scene.

    Successors may repeat within the step (several popped nodes reach one vertex): all copies
    got the same slot and the copy that claimed a new slot creates the node. Among the copies
    that improve g, the lowest g wins, then the lowest row (two scatter-mins into the `winner`
    scratch: the float bits of g, which order like the floats for g > 0, then the row index),
    so g, parent, edge cost and f all come from one row.

    Every large array is gathered before a single in-place scatter whose indices depend on the
    gather: otherwise XLA copies the whole array inside the loop (seen: 3x slower at 2^19).
    """
    cfg = s.config
    n, k = cfg.capacity, cfg.block
    nb = n // k
    size = cfg.table_size
    m = c.g.shape[0]
    row = jnp.arange(m, dtype=jnp.int32)
    val = jnp.where(c.valid, s.table.value[jnp.maximum(slot, 0)], -1)
    rep = c.valid & (hashtable.claimed_by(val) == row)  # one row per newly claimed vertex
    rank = jnp.cumsum(rep) - 1
    fits = rank < n - s.n_nodes
    overflow = jnp.any(rep & ~fits)
    rep = rep & fits
    rep_node = (s.n_nodes + rank).astype(jnp.int32)
    value = s.table.value.at[jnp.where(rep, slot, size)].set(rep_node, mode="drop")
    node = jnp.where(c.valid, value[jnp.maximum(slot, 0)], -1)
    safe = jnp.maximum(node, 0)
    # Copies of a new vertex that did not fit keep node < 0 and are dropped.
    better = (node >= 0) & (c.g < s.g[safe])
    at = jnp.where(better, node, n)
    g_bits = jax.lax.bitcast_convert_type(c.g, jnp.int32)
    scratch = s.winner.at[at].min(g_bits, mode="drop")
    best_bits = scratch[safe]
    best = better & (g_bits == best_bits)
    scratch = scratch.at[jnp.where(better & (best_bits > 0), node, n)].set(_NO_ROW, mode="drop")
    at = jnp.where(best, node, n)
    scratch = scratch.at[at].min(row, mode="drop")
    best_row = scratch[safe]
    win = best & (best_row == row)
    winner = scratch.at[jnp.where(best & (best_row >= 0), node, n)].set(_NO_ROW, mode="drop")
    tgt = jnp.where(win, node, n)
    put = jnp.where(rep, rep_node, n)
    goal_hit = win & c.is_goal
    any_goal = jnp.any(goal_hit)
    return s.replace(
        table=s.table.replace(value=value),
        node_key0=s.node_key0.at[put].set(c.key0, mode="drop"),
        node_key1=s.node_key1.at[put].set(c.key1, mode="drop"),
        g=s.g.at[jnp.where(win, node, n)].set(c.g, mode="drop"),
        winner=winner,
        parent=s.parent.at[tgt].set(c.from_node, mode="drop"),
        edge_cost=s.edge_cost.at[tgt].set(c.cost, mode="drop"),
        f_open=s.f_open.at[tgt].set(c.f, mode="drop"),
        block_min=s.block_min.at[jnp.where(win, node // k, nb)].min(c.f, mode="drop"),
        n_nodes=s.n_nodes + jnp.sum(rep).astype(jnp.int32),
        g_goal=jnp.where(any_goal, jnp.min(jnp.where(goal_hit, c.g, jnp.inf)), s.g_goal),
        goal_node=jnp.where(any_goal, jnp.max(jnp.where(goal_hit, node, -1)), s.goal_node),
        status=jnp.where(overflow & (s.status == RUNNING), CAPACITY, s.status).astype(jnp.int32))


def _batched_step(s: SearchState) -> SearchState:
    """One step of every scene of a batched state (leading axis B)."""
    s, cand = jax.vmap(_expand)(s)
    table, slot = hashtable.find_or_claim(s.table, cand.key0, cand.key1, cand.valid,
                                          s.config.window)
    return jax.vmap(_relax)(s.replace(table=table), cand, slot)


def _add_batch(tree):
    return jax.tree.map(lambda x: jnp.asarray(x)[None], tree)


def _drop_batch(tree):
    return jax.tree.map(lambda x: x[0], tree)


@jax.jit
def run_chunk(state: SearchState, n_steps) -> SearchState:
    """Run up to n_steps steps (traced int) of a single or batched state, stopping as soon as
    every scene is done; finished scenes are frozen. Jitted; the caller checks a clock between
    chunks."""
    single = state.status.ndim == 0
    s = _add_batch(state) if single else state

    def cond(carry):
        i, s = carry
        return (i < n_steps) & jnp.any(s.status == RUNNING)

    def body(carry):
        i, s = carry
        return i + 1, _batched_step(s)

    _, s = jax.lax.while_loop(cond, body, (jnp.asarray(0, jnp.int32), s))
    return _drop_batch(s) if single else s


_INPUTS = ("lattice", "cost_data", "z_goal", "eps", "max_steps", "max_expansions")


def _run_chunk_split(arrays: SearchState, inputs: dict, n_steps):
    state = run_chunk.__wrapped__(arrays.replace(**inputs), n_steps)
    return state.replace(**{f: None for f in _INPUTS})


# plan() owns the search arrays: donating them lets every chunk update them in place instead of
# copying the whole state (O(B * N)) on entry. The caller's inputs (lattice, cost_data, ...)
# travel as a separate, undonated argument, so their buffers are never invalidated.
_run_chunk_split_donated = jax.jit(_run_chunk_split, donate_argnums=0)


def _run_chunk_donated(state: SearchState, n_steps) -> SearchState:
    inputs = {f: getattr(state, f) for f in _INPUTS}
    out = _run_chunk_split_donated(state.replace(**{f: None for f in _INPUTS}), inputs, n_steps)
    return out.replace(**inputs)


def _finalize_one(s: SearchState) -> SearchState:
    status, min_f, _ = _check(s)
    return s.replace(status=jnp.where(status == RUNNING, TIMEOUT, status).astype(jnp.int32),
                     min_f=jnp.where(s.status == RUNNING, min_f, s.min_f))


def _path_one(s: SearchState, path_max: int):
    dim = s.lattice.dim

    def body(i, carry):
        cur, buf = carry
        buf = buf.at[i].set(cur)
        return jnp.where(cur >= 0, s.parent[jnp.maximum(cur, 0)], -1), buf

    cur, buf = jax.lax.fori_loop(0, path_max, body,
                                 (s.goal_node, jnp.full((path_max,), -1, jnp.int32)))
    length = jnp.sum(buf >= 0).astype(jnp.int32)
    j = jnp.arange(path_max)
    idx = jnp.where(j < length, buf[jnp.maximum(length - 1 - j, 0)], buf[0])
    idx = jnp.maximum(idx, 0)
    z = hashtable.unpack(s.node_key0[idx], s.node_key1[idx], dim) + s.lattice.z_min
    z = jnp.where(s.goal_node >= 0, z, 0)
    # The chain's own cost: ancestors re-opened after the goal was relaxed may have lowered it
    # below g_goal (never above: a parent's g only decreases).
    # Summed start -> goal one edge at a time: the order g itself was accumulated in, and the
    # same bits with or without vmap (a tree reduction's order is not).
    c = jnp.where((j >= 1) & (j < length), s.edge_cost[idx], 0.0)
    total = jax.lax.fori_loop(0, path_max, lambda i, acc: acc + c[i], jnp.float32(0.0))
    cost = jnp.where(s.goal_node >= 0, total, jnp.inf)
    return z, length, (cur < 0) & (s.goal_node >= 0), cost


def _result_one(s: SearchState, path_max: int) -> PlanResult:
    s = _finalize_one(s)
    path, length, complete, cost = _path_one(s, path_max)
    cost = jnp.where(complete, jnp.minimum(cost, s.g_goal), s.g_goal)
    return PlanResult(status=s.status, path=path, path_len=length, path_complete=complete,
                      cost=cost, expansions=s.expansions, steps=s.steps, n_nodes=s.n_nodes,
                      bad_costs=s.bad_costs, wall_s=jnp.asarray(jnp.nan, jnp.float32))


def result(state: SearchState, path_max: int = 1024) -> PlanResult:
    """PlanResult of a single or batched state; scenes still RUNNING are checked once more
    and become TIMEOUT unless the termination test holds. Jittable (path_max static)."""
    if state.status.ndim == 0:
        return _result_one(state, path_max)
    return jax.vmap(lambda s: _result_one(s, path_max))(state)


_result_jit = jax.jit(result, static_argnums=1)


def weighted_astar(lattice: Lattice, edge_cost_fn: EdgeCostFn, cost_data, z_goal, eps=None,
                   heuristic_fn: HeuristicFn | None = None, *,
                   settings: SearchSettings | None = None, max_steps: int = 100_000,
                   **overrides) -> PlanResult:
    """The whole search of one scene as one pure function (jittable, vmappable over scenes).

    Runs until the scene is done or max_steps (then TIMEOUT); no wall clock (use `plan`).
    settings: `SearchSettings` (pop_batch, capacity, path_max; eps unless given); overrides:
    any of its fields, or of SearchConfig's. Concrete z_goal is checked against the lattice
    (ValueError naming the value); traced inputs are not checked.
    """
    settings, eps, config_kw = _settings(settings, eps, overrides)
    if all(_is_concrete(x) for x in (z_goal, lattice.z_min, lattice.z_max)):
        lat.check_vertex(lattice, z_goal)
    config = SearchConfig(edge_cost_fn, heuristic_fn, settings.pop_batch, settings.capacity,
                          **config_kw)
    return _solve(config, lattice, cost_data, jnp.asarray(z_goal, jnp.int32),
                  jnp.asarray(eps, jnp.float32), jnp.asarray(max_steps, jnp.int32),
                  settings.path_max)


def _is_concrete(x) -> bool:
    try:
        np.asarray(x)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return False
    return True


@functools.partial(jax.jit, static_argnums=(0, 6))
def _solve(config, lattice, cost_data, z_goal, eps, max_steps, path_max):
    state = init(config, lattice, cost_data, z_goal, eps, max_steps)
    state = run_chunk(state, max_steps + 1)
    return result(state, path_max)


_init_batched = jax.jit(jax.vmap(init, in_axes=(None, 0, 0, 0, 0, None, None)),
                       static_argnums=0)


def plan(lattice: Lattice, edge_cost_fn: EdgeCostFn, cost_data, z_goal, eps=None,
         heuristic_fn: HeuristicFn | None = None, *, settings: SearchSettings | None = None,
         max_steps: int = 1_000_000, chunk_s: float = 0.05, **overrides) -> PlanResult:
    """Host-side planner: jitted chunks of steps until every scene is done or timeout_s.

    lattice, cost_data and z_goal describe one scene ((D,) lattice fields, (D,) z_goal) or B
    scenes (a leading axis B on every leaf); eps is a float or (B,) (None: the settings').
    settings: `SearchSettings` (default: its defaults); overrides: any of its fields (e.g.
    pop_batch=8, timeout_s=60.0), or of SearchConfig's (table_factor, block_size, window).
    Compilation (on the first call with a config and shapes) happens before the clock starts
    and is not counted. Chunks are sized to last about chunk_s. Returns a PlanResult (batched
    like the input) whose wall_s is each scene's time to finish; scenes unfinished at
    timeout_s get TIMEOUT.

    compact_to: once at most this many scenes of a larger batch are still running, they go on
    alone in a batch of compact_to (padded with a finished scene). A step costs in proportion to
    the batch, so the last, hardest scenes get many more steps before timeout_s; each scene's
    search is the same step for step. That batch size compiles once, outside the clock. 0 = off.
    max_expansions: a deterministic budget of expanded nodes per scene (BUDGET when spent);
    None = none. Raises ValueError (naming the value) for a start or goal outside the lattice.
    """
    settings, eps, config_kw = _settings(settings, eps, overrides)
    timeout_s, compact_to, path_max = settings.timeout_s, settings.compact_to, settings.path_max
    pop_batch, capacity = settings.pop_batch, settings.capacity
    batched = np.ndim(lattice.q_start) == 2
    lat.check_vertex(lattice, z_goal)  # before batching, so errors name the caller's index
    if not batched:
        lattice, cost_data = _add_batch(lattice), _add_batch(cost_data)
        z_goal = np.asarray(z_goal)[None]
    z_goal = lat.check_vertex(lattice, z_goal)
    n_scenes = z_goal.shape[0]
    eps = np.broadcast_to(np.asarray(eps, np.float64), (n_scenes,))
    if not np.all(np.isfinite(eps)) or np.any(eps < 1.0):
        raise ValueError(f"eps must be finite and >= 1, got {eps}")
    if not 0 <= int(max_steps) < 2 ** 31 - 1:
        raise ValueError(f"max_steps must be in [0, 2**31 - 1), got {max_steps}")
    max_expansions = settings.max_expansions
    budget = NO_BUDGET if max_expansions is None else int(max_expansions)
    config = SearchConfig(edge_cost_fn, heuristic_fn, pop_batch, capacity, **config_kw)
    state = _init_batched(config, lattice, cost_data, jnp.asarray(z_goal),
                          jnp.asarray(eps, jnp.float32), jnp.asarray(max_steps, jnp.int32),
                          jnp.asarray(budget, jnp.int32))
    state = jax.block_until_ready(_run_chunk_donated(state, 0))  # compiles outside the clock
    done_at = np.full((n_scenes,), np.nan)
    rows = np.arange(n_scenes)  # the scene of each row of `state` (-1: padding)
    finished: list[tuple[np.ndarray, PlanResult]] = []  # results taken out by compaction
    n_steps = 1
    t0 = time.perf_counter()
    while True:
        t_chunk = time.perf_counter()
        steps_before = int(np.max(np.asarray(state.steps)))
        state = _run_chunk_donated(state, n_steps)
        status = np.asarray(state.status)
        now = time.perf_counter()
        stopped = rows[(status != RUNNING) & (rows >= 0)]
        done_at[stopped[np.isnan(done_at[stopped])]] = now - t0
        if np.all(status != RUNNING) or now - t0 >= timeout_s:
            break
        ran = max(1, int(np.max(np.asarray(state.steps))) - steps_before)
        per_step = (now - t_chunk) / ran
        if 0 < compact_to < len(rows) and np.sum(status == RUNNING) <= compact_to:
            # Off the clock, like the final results and the first compile: the finished rows'
            # results and the compile of the smaller batch.
            t_pause = time.perf_counter()
            state, rows, piece = _compact(state, rows, status, compact_to, path_max)
            finished.append(piece)
            state = jax.block_until_ready(_run_chunk_donated(state, 0))  # compiles, 0 steps
            t0 += time.perf_counter() - t_pause
            per_step = per_step * compact_to / len(status)
        budget = min(chunk_s, timeout_s - (time.perf_counter() - t0))
        n_steps = int(np.clip(budget / max(per_step, 1e-9), 1, 1 << 20))
    elapsed = time.perf_counter() - t0
    res = _result_jit(state, path_max)
    real = np.flatnonzero(rows >= 0)
    res = _merge([(rows[real], jax.tree.map(lambda x: x[real], res))] + finished)
    wall = np.where(np.isnan(done_at), elapsed, done_at).astype(np.float32)
    res = res.replace(wall_s=jnp.asarray(wall))
    return res if batched else _drop_batch(res)


def _compact(state: SearchState, rows, status, size: int, path_max: int):
    """(state of the running rows padded to `size` with copies of a finished one (frozen,
    scene -1), their scenes, (scene indices, PlanResult) of the finished rows)."""
    running = np.flatnonzero(status == RUNNING)
    stopped = np.flatnonzero(status != RUNNING)
    res = _result_jit(state, path_max)
    piece = (rows[stopped], jax.tree.map(lambda x: x[stopped], res))
    sel = np.concatenate([running, np.full(size - running.size, stopped[0])])
    new_rows = np.concatenate([rows[running], np.full(size - running.size, -1)])
    return jax.tree.map(lambda x: x[sel], state), new_rows, piece


def _merge(pieces: list[tuple[np.ndarray, PlanResult]]) -> PlanResult:
    """One PlanResult ordered by scene from (scene indices, rows) pieces covering every scene."""
    order = np.argsort(np.concatenate([r for r, _ in pieces]))
    return jax.tree.map(lambda *xs: jnp.concatenate(xs)[order], *[t for _, t in pieces])


def path_q(lattice: Lattice, res: PlanResult) -> jax.Array:
    """(..., L_max, D) float32 configurations of a result's path (padding repeats the goal)."""
    return lat.vertex(jax.tree.map(lambda x: x[..., None, :], lattice), res.path)
