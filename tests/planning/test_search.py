"""Batched Weighted A* against a plain heapq reference on random small lattices."""

from __future__ import annotations

import functools
import time

import heapq_reference as ref  # tests/planning is on sys.path (pytest prepend import mode)
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from blindjax.planning import lattice as lat
from blindjax.planning import search
from blindjax.planning.lattice import Lattice

CAPACITY = 4096
SIDE = {2: 12, 3: 6, 4: 3}  # box half-width per D: at most ~2400 vertices


@st.composite
def problems(draw):
    """A random lattice problem; sizes come from a numpy RNG (hypothesis would shrink them to
    trivial boxes): boxes of up to ~2400 vertices, walls on up to 15 % of edges and up to 35 %
    of vertices blocked (some goals end up unreachable)."""
    dim = draw(st.sampled_from([2, 3, 4]))
    rng = np.random.default_rng(draw(st.integers(0, 2 ** 32 - 1)))
    s = SIDE[dim]
    z_min = -rng.integers(s // 3, s + 1, dim).astype(np.int32)
    z_max = rng.integers(s // 3, s + 1, dim).astype(np.int32)
    z_goal = rng.integers(z_min, z_max + 1).astype(np.int32)
    res = rng.choice([0.05, 0.1, 0.25], dim).astype(np.float32)
    q_start = rng.choice([-1.0, 0.0, 0.5], dim)
    cost = ref.make_cost(res, z_goal, rng.integers(0, 2 ** 32), rng.integers(0, 151),
                         rng.integers(0, 351))
    return dict(lattice=Lattice.create(q_start, res, z_min, z_max), z_goal=z_goal, cost=cost)


def _reference(p, eps=1.0):
    la = p["lattice"]
    return ref.weighted_astar_ref(np.asarray(la.z_min), np.asarray(la.z_max), p["z_goal"],
                                  np.asarray(la.resolution),
                                  functools.partial(ref.toy_cost_np, p["cost"]), eps)


def _solve(p, eps=1.0, pop_batch=8, capacity=CAPACITY, **kw):
    return search.weighted_astar(p["lattice"], ref.toy_cost, p["cost"], p["z_goal"], eps,
                                 pop_batch=pop_batch, capacity=capacity, **kw)


def _check_path(p, r):
    """The path is a valid lattice path start -> goal whose toy costs sum to r.cost."""
    n = int(r.path_len)
    assert bool(r.path_complete)
    z = np.asarray(r.path[:n])
    la = p["lattice"]
    assert np.all(z[0] == 0) and np.all(z[-1] == p["z_goal"])
    assert np.all(z >= np.asarray(la.z_min)) and np.all(z <= np.asarray(la.z_max))
    if n == 1:
        assert float(r.cost) == 0.0
        return
    step = z[1:] - z[:-1]
    assert np.all(np.abs(step).sum(axis=1) == 1)
    joint = np.argmax(np.abs(step), axis=1)
    action = (2 * joint + (step[np.arange(n - 1), joint] < 0)).astype(np.int32)
    costs = ref.toy_cost_np(p["cost"], z[:-1], action)
    assert np.all(np.isfinite(costs))
    total = np.float32(0)
    for c in costs:
        total = np.float32(total + c)
    np.testing.assert_allclose(float(total), float(r.cost), rtol=1e-5)
    assert np.all(np.asarray(r.path[n:]) == p["z_goal"])  # padded with the goal


def _assert_same(a: search.PlanResult, b: search.PlanResult):
    for f in ("status", "path", "path_len", "path_complete", "cost", "expansions", "steps",
              "n_nodes", "bad_costs"):
        np.testing.assert_array_equal(np.asarray(getattr(a, f)), np.asarray(getattr(b, f)),
                                      err_msg=f)


@settings(max_examples=15, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=problems(), pop_batch=st.sampled_from([1, 8]))
def test_eps1_matches_reference_optimum(p, pop_batch):
    cost_ref, _, _ = _reference(p)
    r = _solve(p, 1.0, pop_batch)
    if np.isinf(cost_ref):
        assert int(r.status) == search.NO_PATH
        assert np.isinf(float(r.cost)) and int(r.path_len) == 0
        return
    assert int(r.status) == search.FOUND
    np.testing.assert_allclose(float(r.cost), cost_ref, rtol=1e-5)
    _check_path(p, r)
    assert int(r.bad_costs) == 0


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=problems(), eps=st.sampled_from([1.5, 3.0, 10.0]), pop_batch=st.sampled_from([1, 8]))
def test_eps_bound(p, eps, pop_batch):
    cost_ref, r = _solve_within_bound(p, eps, pop_batch)
    if r is not None:
        _check_path(p, r)


def _solve_within_bound(p, eps, pop_batch):
    """Solve p; NO_PATH exactly when the heapq reference finds none, else FOUND within eps.
    Returns (reference cost, result), result None for no path."""
    cost_ref, _, _ = _reference(p)
    r = _solve(p, eps, pop_batch)
    if np.isinf(cost_ref):
        assert int(r.status) == search.NO_PATH
        return cost_ref, None
    assert int(r.status) == search.FOUND
    assert float(r.cost) <= eps * cost_ref * (1 + 1e-5)
    return cost_ref, r


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=problems(), eps=st.sampled_from([1.0, 1.0, 2.0, 5.0]),
       pop_batch=st.sampled_from([1, 8, 32]))
def test_reference_randomized_slow(p, eps, pop_batch):
    cost_ref, r = _solve_within_bound(p, eps, pop_batch)
    if r is None:
        return
    if eps == 1.0:
        np.testing.assert_allclose(float(r.cost), cost_ref, rtol=1e-5)
    _check_path(p, r)


def test_batch_popping_reexpands_and_stays_optimal():
    """P = 64 pops nodes before their g is final (expansions > nodes): re-opening keeps eps = 1
    optimal, at the price of more expansions than P = 8 or the one-at-a-time reference."""
    la = Lattice.create(np.zeros(2), [0.1, 0.05], [-20, -20], [20, 20])
    z_goal = np.array([15, -12], np.int32)
    p = dict(lattice=la, z_goal=z_goal, cost=ref.make_cost(la.resolution, z_goal, 2, 100, 250))
    cost_ref, _, exp_ref = _reference(p)
    r = _solve(p, 1.0, pop_batch=64)
    assert int(r.status) == search.FOUND
    assert int(r.expansions) > int(r.n_nodes) and int(r.expansions) > exp_ref
    np.testing.assert_allclose(float(r.cost), cost_ref, rtol=1e-5)
    _check_path(p, r)


@settings(max_examples=8, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(p=problems(), eps=st.sampled_from([1.0, 4.0]))
def test_walled_goal_is_no_path(p, eps):
    p = dict(p, cost=p["cost"].replace(wall_goal=jnp.asarray(True)))
    if np.all(p["z_goal"] == 0):
        return  # the start is the goal: trivially FOUND
    la = p["lattice"]
    n_reach = ref.reachable(np.asarray(la.z_min), np.asarray(la.z_max),
                            functools.partial(ref.toy_cost_np, p["cost"]))
    r = _solve(p, eps)
    assert int(r.status) == search.NO_PATH
    assert int(r.path_len) == 0 and np.isinf(float(r.cost))
    # Every reachable vertex except the (walled) goal was stored and expanded at least once.
    assert int(r.n_nodes) == n_reach
    assert int(r.expansions) >= n_reach


def test_capacity_exhaustion():
    la = Lattice.create(np.zeros(2), [0.1, 0.1], [-200, -200], [200, 200])
    z_goal = np.array([150, -150], np.int32)
    cost = ref.make_cost(la.resolution, z_goal, 7, 50, 100)
    r = search.weighted_astar(la, ref.toy_cost, cost, z_goal, 1.0, pop_batch=8, capacity=256)
    assert int(r.status) == search.CAPACITY
    assert int(r.n_nodes) <= 256 and np.isinf(float(r.cost))


def test_max_steps_is_timeout():
    la = Lattice.create(np.zeros(2), [0.1, 0.1], [-20, -20], [20, 20])
    z_goal = np.array([10, 10], np.int32)
    cost = ref.make_cost(la.resolution, z_goal, 3, 0, 0)
    r = _solve(dict(lattice=la, z_goal=z_goal, cost=cost), 1.0, pop_batch=1, max_steps=5)
    assert int(r.status) == search.TIMEOUT and int(r.steps) == 5
    assert int(r.expansions) == 5 and np.isinf(float(r.cost))
    # Same compiled search, larger budget (max_steps is traced): greedy eps goes straight there.
    r = _solve(dict(lattice=la, z_goal=z_goal, cost=cost), 1000.0, pop_batch=1)
    assert int(r.status) == search.FOUND and int(r.path_len) == 21


def test_expansion_budget_is_deterministic():
    """max_expansions stops a search with BUDGET once that many nodes were expanded (checked
    before each step: at most pop_batch - 1 more), the same way every run; a budget the
    search does not need changes nothing (compared with heapq's optimum, eps = 1)."""
    la = Lattice.create(np.zeros(2), [0.1, 0.1], [-60, -60], [60, 60])
    z_goal = np.array([40, -30], np.int32)
    cost = ref.make_cost(la.resolution, z_goal, 7, 50, 100)
    p = dict(lattice=la, z_goal=z_goal, cost=cost)
    free = search.plan(la, ref.toy_cost, cost, z_goal, 1.0, pop_batch=8, capacity=CAPACITY,
                       timeout_s=60.0)
    assert int(free.status) == search.FOUND
    assert float(free.cost) == pytest.approx(_reference(p)[0], rel=1e-5)
    n = int(free.expansions)
    runs = [search.plan(la, ref.toy_cost, cost, z_goal, 1.0, pop_batch=8, capacity=CAPACITY,
                        timeout_s=60.0, max_expansions=n // 3) for _ in range(2)]
    for r in runs:
        assert int(r.status) == search.BUDGET and n // 3 <= int(r.expansions) < n // 3 + 8
    _assert_same(runs[0], runs[1])
    roomy = search.plan(la, ref.toy_cost, cost, z_goal, 1.0, pop_batch=8, capacity=CAPACITY,
                        timeout_s=60.0, max_expansions=10 * n)
    _assert_same(roomy, free)
    with pytest.raises(ValueError, match="max_expansions must be a positive int below 2"):
        search.plan(la, ref.toy_cost, cost, z_goal, 1.0, pop_batch=8, capacity=CAPACITY,
                    max_expansions=0)


def _sleepy_cost(data, q_from, q_to, z_from, action):
    """toy_cost plus a 2 ms host sleep per step, so a search reliably outlasts a timeout."""
    def sleep(x):
        time.sleep(0.002)
        return x
    c = ref.toy_cost(data, q_from, q_to, z_from, action)
    return jax.pure_callback(sleep, jax.ShapeDtypeStruct(c.shape, c.dtype), c,
                             vmap_method="sequential")


def test_wall_clock_timeout():
    la = Lattice.create(np.zeros(2), [0.1, 0.1], [-500, -500], [500, 500])
    z_goal = np.array([400, 400], np.int32)
    cost = ref.make_cost(la.resolution, z_goal, 11, 0, 0)
    r = search.plan(la, _sleepy_cost, cost, z_goal, 1.0, pop_batch=8, capacity=CAPACITY,
                    timeout_s=0.3)
    assert int(r.status) == search.TIMEOUT
    assert 0.3 <= float(r.wall_s) < 1.5
    assert 0 < int(r.steps) < 0.3 / 0.002 + 5


def test_start_is_goal():
    la = Lattice.create(np.zeros(3), [0.1] * 3, [-2] * 3, [2] * 3)
    z0 = np.zeros(3, np.int32)
    r = _solve(dict(lattice=la, z_goal=z0, cost=ref.make_cost(la.resolution, z0, 0)))
    assert int(r.status) == search.FOUND and float(r.cost) == 0.0
    assert int(r.path_len) == 1 and int(r.expansions) == 0
    np.testing.assert_array_equal(np.asarray(r.path[:3]), 0)


def _batch_problems(n, dim=3, seed0=0):
    rng = np.random.default_rng(seed0)
    out = []
    for i in range(n):
        z_min = -rng.integers(0, 5, dim)
        z_max = rng.integers(0, 5, dim)
        z_goal = np.array([rng.integers(a, b + 1) for a, b in zip(z_min, z_max)], np.int32)
        res = rng.choice([0.05, 0.1, 0.25], dim).astype(np.float32)
        wall_goal = i == 1
        out.append(dict(lattice=Lattice.create(rng.uniform(-1, 1, dim), res, z_min, z_max),
                        z_goal=z_goal,
                        cost=ref.make_cost(res, z_goal, rng.integers(0, 2 ** 31), 100, 200,
                                           wall_goal)))
    return out


def _row(tree, i):
    return jax.tree.map(lambda x: x[i], tree)


def _stack(trees):
    return jax.tree.map(lambda *x: jnp.stack([jnp.asarray(v) for v in x]), *trees)


def test_batched_plan_equals_per_scene():
    ps = _batch_problems(5)
    eps = np.array([1.0, 1.0, 2.0, 1.0, 3.0])
    kw = dict(pop_batch=8, capacity=CAPACITY, path_max=1024)
    rb = search.plan(_stack([p["lattice"] for p in ps]), ref.toy_cost,
                     _stack([p["cost"] for p in ps]), np.stack([p["z_goal"] for p in ps]),
                     eps, **kw)
    assert rb.status.shape == (5,) and rb.path.shape == (5, 1024, 3) and rb.wall_s.shape == (5,)
    assert int(rb.status[1]) == search.NO_PATH
    for i, p in enumerate(ps):
        r1 = search.plan(p["lattice"], ref.toy_cost, p["cost"], p["z_goal"], eps[i], **kw)
        _assert_same(_row(rb, i), r1)
        cost_ref, _, _ = _reference(p, 1.0)
        if np.isfinite(cost_ref):
            assert float(r1.cost) <= eps[i] * cost_ref * (1 + 1e-5)


def test_compacted_batch_equals_per_scene(monkeypatch):
    """Once few scenes run, they go on in a smaller batch: every scene's result is unchanged."""
    ps = _batch_problems(12, seed0=3)
    eps = np.array([1.0, 2.0] * 6)
    calls = []

    def spy(*a, **k):
        calls.append(int(np.sum(a[2] == search.RUNNING)))
        return compact(*a, **k)

    compact = search._compact
    monkeypatch.setattr(search, "_compact", spy)
    kw = dict(pop_batch=2, capacity=CAPACITY, chunk_s=1e-9)  # one step per chunk
    rb = search.plan(_stack([p["lattice"] for p in ps]), ref.toy_cost,
                     _stack([p["cost"] for p in ps]), np.stack([p["z_goal"] for p in ps]),
                     eps, compact_to=4, **kw)
    assert len(calls) == 1 and 1 <= calls[0] <= 4  # it did compact, once
    assert int(rb.status[1]) == search.NO_PATH
    assert np.all(np.isfinite(np.asarray(rb.wall_s)))
    for i, p in enumerate(ps):
        r1 = search.plan(p["lattice"], ref.toy_cost, p["cost"], p["z_goal"], eps[i], **kw)
        _assert_same(_row(rb, i), r1)


def test_vmap_weighted_astar_equals_per_scene():
    ps = _batch_problems(4, dim=2, seed0=5)
    solve = functools.partial(search.weighted_astar, edge_cost_fn=ref.toy_cost, pop_batch=8,
                              capacity=CAPACITY)
    rb = jax.jit(jax.vmap(lambda la, c, zg, e: solve(la, cost_data=c, z_goal=zg, eps=e)))(
        _stack([p["lattice"] for p in ps]), _stack([p["cost"] for p in ps]),
        jnp.stack([p["z_goal"] for p in ps]), jnp.array([1.0, 2.0, 1.0, 1.5]))
    for i, p in enumerate(ps):
        r1 = solve(p["lattice"], cost_data=p["cost"], z_goal=p["z_goal"],
                   eps=[1.0, 2.0, 1.0, 1.5][i])
        _assert_same(_row(rb, i), r1)


def test_extra_heuristic_and_bad_costs():
    la = Lattice.create(np.zeros(2), [0.1, 0.2], [-6, -6], [6, 6])
    z_goal = np.array([5, -4], np.int32)
    cost = ref.make_cost(la.resolution, z_goal, 5, 50, 100)
    base = _solve(dict(lattice=la, z_goal=z_goal, cost=cost))
    # An admissible extra heuristic (the L-inf distance) keeps the optimum.
    def linf(data, q, z):
        return jnp.max(jnp.abs((z - data.z_goal) * data.resolution), axis=-1)
    r = search.weighted_astar(la, ref.toy_cost, cost, z_goal, 1.0, linf, pop_batch=8,
                              capacity=CAPACITY)
    assert int(r.status) == search.FOUND
    np.testing.assert_allclose(float(r.cost), float(base.cost), rtol=1e-6)

    # NaN and non-positive costs are pruned and counted, never crash.
    def broken(data, q_from, q_to, z_from, action):
        c = ref.toy_cost(data, q_from, q_to, z_from, action)
        return jnp.where(action == 0, jnp.nan, jnp.where(action == 3, -1.0, c))
    r = search.weighted_astar(la, broken, cost, z_goal, 1.0, pop_batch=8, capacity=CAPACITY)
    assert int(r.bad_costs) > 0
    assert int(r.status) in (search.FOUND, search.NO_PATH)


def test_host_boundary_errors():
    la = Lattice.create(np.zeros(2), [0.1, 0.1], [-3, -3], [3, 3])
    cost = ref.make_cost(la.resolution, [0, 0], 0)
    with pytest.raises(ValueError, match=r"z_goal\[1\]=7"):
        search.plan(la, ref.toy_cost, cost, np.array([0, 7]), capacity=64, pop_batch=2)
    with pytest.raises(ValueError, match=r"z_goal\[0\]=-4"):
        search.weighted_astar(la, ref.toy_cost, cost, np.array([-4, 0]), capacity=64,
                              pop_batch=2)
    with pytest.raises(ValueError, match=r"z_goal\[1, 0\]=9"):
        search.plan(_stack([la, la]), ref.toy_cost, _stack([cost, cost]),
                    np.array([[0, 0], [9, 0]]), capacity=64, pop_batch=2)
    bad = la.replace(z_min=jnp.array([1, -3], jnp.int32))
    with pytest.raises(ValueError, match="start"):
        search.plan(bad, ref.toy_cost, cost, np.array([1, 0]), capacity=64, pop_batch=2)
    with pytest.raises(ValueError, match=r"q_start\[1\]=2.5"):
        Lattice.from_limits([0.0, 2.5], 0.1, [-1, -1], [1, 1])
    with pytest.raises(ValueError, match=r"q_goal\[0\]=1.5"):
        lat.snap_goal(la, [1.5, 0.0])
    with pytest.raises(ValueError, match="eps"):
        search.plan(la, ref.toy_cost, cost, np.array([1, 0]), 0.5, capacity=64, pop_batch=2)
    with pytest.raises(ValueError, match="capacity"):
        search.plan(la, ref.toy_cost, cost, np.array([1, 0]), capacity=100, pop_batch=2)
    with pytest.raises(ValueError, match=r"compact_to must be >= 0 \(0 = off\), got -1"):
        search.plan(la, ref.toy_cost, cost, np.array([1, 0]), capacity=64, pop_batch=2,
                    compact_to=-1)


def test_lattice_from_limits_and_snap():
    la = Lattice.from_limits([0.0, 1.0], [0.1, 0.25], [-0.35, -1.0], [0.3, 1.5])
    np.testing.assert_array_equal(np.asarray(la.z_min), [-3, -8])
    np.testing.assert_array_equal(np.asarray(la.z_max), [3, 2])
    z, d = lat.snap_goal(la, [0.12, 1.3])
    np.testing.assert_array_equal(z, [1, 1])
    np.testing.assert_allclose(d, np.hypot(0.02, 0.05), atol=1e-6)
    z, d = lat.snap_goal(la, [0.34, 1.5])  # nearest existing vertex: clipped to z_max
    np.testing.assert_array_equal(z, [3, 2])
    with pytest.raises(ValueError, match="spans"):
        Lattice.from_limits(np.zeros(6), 0.001, -np.ones(6), np.ones(6))
