"""Cost models against brute-force references and the completeness properties of the paper."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import blindjax.robot as R
from blindjax import world as W
from blindjax.planning import chs, cmax, costs
from blindjax.stages import PLANNERS

ROBOT = R.ur10e()
GRID = W.VoxelGrid.create([0.2, -0.64, -0.6], (40, 64, 40))
Q0 = np.array([2.773, -0.164, 2.007, 1.299, -1.202, 0.962], np.float32)  # flange at (0.6, 0, -0.15)


def random_edges(rng, n, spread=0.6, step=0.03):
    q0 = Q0 + rng.uniform(-spread, spread, (n, 6)).astype(np.float32)
    a = rng.integers(0, 12, n)
    q1 = q0.copy()
    q1[np.arange(n), a // 2] += np.where(a % 2 == 0, step, -step)
    return q0, q1, a.astype(np.int32)


def random_world(rng, n_pipes=6):
    prims = []
    for _ in range(n_pipes):
        x, z = rng.uniform(0.45, 0.9), rng.uniform(-0.45, 0.1)
        prims.append(W.capsule([x, -0.5, z], [x + rng.uniform(-0.1, 0.1), 0.5, z], rng.uniform(0.01, 0.03)))
    return np.asarray(W.rasterize(GRID, W.concat(*prims)))


def test_kappa_counts_equal_the_world_swept_count():
    rng = np.random.default_rng(0)
    q0, q1, _ = random_edges(rng, 24)
    # three sets: two scattered over the grid, one in a small box (with invalid slots)
    small = np.argwhere(rng.random((8, 8, 8)) < 0.3)[:100] + np.array([10, 28, 12])
    kappa = np.stack([np.argwhere(rng.random(GRID.shape) < 0.01)[:300],
                      np.argwhere(rng.random(GRID.shape) < 0.01)[-300:],
                      np.resize(small, (300, 3))]).astype(np.int32)
    valid = rng.random(kappa.shape[:2]) < 0.9
    valid[2, len(small):] = False
    t = np.array([0.5, 1.0], np.float32)[:, None]
    spheres = R.link_spheres(ROBOT, (1 - t) * q0[:, None] + t * q1[:, None]).reshape(24, -1, 4)
    margin = W.swept_margin(GRID)
    ours = np.asarray(chs.kappa_counts(GRID, spheres, margin, kappa, valid,
                                         n_near=spheres.shape[1]))
    for i in range(24):
        for h in range(3):
            ref = W.sphere_count(GRID, spheres[i], margin, kappa[h], valid[h])
            assert ours[i, h] == int(ref), (i, h)
    assert np.all(ours.sum(axis=0) > 0)
    # fewer tested samples can only lower the count (never prune falsely)
    few = np.asarray(chs.kappa_counts(GRID, spheres, margin, kappa, valid, n_near=4))
    assert np.all(few <= ours) and np.any(few < ours)


def test_pack_sets_keeps_the_counts_and_lists_the_valid_voxels_first():
    rng = np.random.default_rng(5)
    data = costs.empty_cost_data(GRID, 4, 64, 1)
    idx = rng.integers(0, 40, (4, 64, 3)).astype(np.int32)
    valid = rng.random((4, 64)) < 0.2  # holes, as subtract_free leaves them
    valid[1] = False  # an emptied set between used ones
    data = data.replace(kappa_idx=jnp.asarray(idx), kappa_valid=jnp.asarray(valid))
    packed = costs.pack_sets(data)
    assert packed.kappa_idx.shape == (4, 64, 3) and packed.kappa_exact.shape == (4,)
    for h in range(4):
        assert np.all(np.asarray(packed.kappa_valid[h]) == (np.arange(64) < valid[h].sum()))
        got = {tuple(v) for v in np.asarray(packed.kappa_idx[h])[np.asarray(packed.kappa_valid[h])]}
        assert got == {tuple(v) for v in idx[h][valid[h]]}
    flat_set = np.asarray(packed.flat_set)
    n = int(valid.sum())
    assert np.all(flat_set[:n] >= 0) and np.all(flat_set[n:] == -1)
    assert np.array_equal(np.bincount(flat_set[:n], minlength=4), valid.sum(axis=1))
    q0, q1, _ = random_edges(rng, 16)
    spheres = R.link_spheres(ROBOT, q1)
    margin = W.swept_margin(GRID)
    before = chs.kappa_counts(GRID, spheres, margin, data.kappa_idx, data.kappa_valid, 99)
    after = chs.kappa_counts(GRID, spheres, margin, packed.kappa_idx, packed.kappa_valid, 99,
                             packed.flat_idx, packed.flat_set)
    np.testing.assert_array_equal(np.asarray(before), np.asarray(after))
    assert costs.pack_sets(data, 2).kappa_idx.shape == (2, 64, 3)


def test_kappa_counts_do_not_depend_on_empty_slots_or_the_round_size():
    """The loop plans with every slot: empty ones (unused, or emptied by free space) count
    nothing and do not move the nearest-sample selection; the flat list's rounds do not
    change a count."""
    rng = np.random.default_rng(7)
    q0, q1, _ = random_edges(rng, 32)
    t = np.array([0.5, 1.0], np.float32)[:, None]
    spheres = R.link_spheres(ROBOT, (1 - t) * q0[:, None] + t * q1[:, None]).reshape(32, -1, 4)
    margin = W.swept_margin(GRID)
    sets = [np.argwhere(rng.random(GRID.shape) < 0.004)[:100] for _ in range(3)]
    kappa = np.stack([np.resize(s, (128, 3)) for s in sets]).astype(np.int32)
    valid = np.zeros((3, 128), bool)
    for h, s in enumerate(sets):
        valid[h, :len(s)] = True
    want = np.asarray(chs.kappa_counts(GRID, spheres, margin, kappa, valid, n_near=16))
    assert want.sum() > 0
    # the same sets in slots 0, 2, 5 of 8, the other slots empty (with stale voxels)
    slots = [0, 2, 5]
    big_idx = rng.integers(0, 40, (8, 128, 3)).astype(np.int32)
    big_valid = np.zeros((8, 128), bool)
    big_idx[slots], big_valid[slots] = kappa, valid
    for block in (8, 256):
        got = np.asarray(chs.kappa_counts(GRID, spheres, margin, big_idx, big_valid, n_near=16,
                                          block=block))
        np.testing.assert_array_equal(got[:, slots], want)
        assert np.all(np.delete(got, slots, axis=1) == 0)


def test_chs_validity_is_the_product_formula():
    rng = np.random.default_rng(1)
    counts = rng.integers(0, 10, (5, 3)).astype(np.float32)
    sizes = np.array([10, 20, 0], np.float32)
    want = np.prod(np.where(sizes > 0, 1 - counts / np.maximum(sizes, 1), 1.0), axis=1)
    got = np.asarray(chs.chs_validity(counts, sizes, np.ones(3, bool)))
    np.testing.assert_allclose(got, want, rtol=1e-6)
    full = np.asarray(chs.chs_validity(np.array([[10.0]]), np.array([10.0]), np.array([False])))
    assert full[0] > 0  # an inexact (subsampled) set never proves invalidity


def test_cmax_penalty_matches_brute_force():
    rng = np.random.default_rng(2)
    inv_z = rng.integers(-3, 4, (7, 6)).astype(np.int32)
    inv_a = rng.integers(0, 3, 7).astype(np.int32)
    valid = np.array([1, 1, 1, 1, 1, 0, 1], bool)
    z = rng.integers(-3, 4, (50, 6)).astype(np.int32)
    z[0] = inv_z[0]
    a = rng.integers(0, 3, 50).astype(np.int32)
    a[0] = inv_a[0]
    got = np.asarray(cmax.cmax_penalty(z, a, inv_z, inv_a, valid, 3.0))
    for i in range(50):
        best = 0.0
        for k in range(7):
            d = np.linalg.norm(z[i] - inv_z[k])
            if valid[k] and inv_a[k] == a[i] and d < 3.0:
                best = max(best, np.inf if d == 0 else 1 / d)
        assert got[i] == pytest.approx(best)
    assert np.isinf(got[0])


@pytest.mark.parametrize("flat", [False, True])
def test_cmax_penalty_in_radians_matches_brute_force(flat):
    """δ and d in radians of a weighted joint-space metric: d = ||Δz · scale||, the inverse
    penalty min(scale) / d, the flat one 1 inside δ; inf only on the discrepancy itself."""
    rng = np.random.default_rng(4)
    scale = np.array([0.02, 0.02, 0.033, 0.135, 0.27, 0.3])
    inv_z = rng.integers(-4, 5, (6, 6)).astype(np.int32)
    inv_a = rng.integers(0, 2, 6).astype(np.int32)
    z = np.concatenate([inv_z[:2], rng.integers(-4, 5, (60, 6))]).astype(np.int32)
    a = np.concatenate([inv_a[:2], rng.integers(0, 2, 60)]).astype(np.int32)
    delta = 0.5
    got = np.asarray(cmax.cmax_penalty(z, a, inv_z, inv_a, np.ones(6, bool), delta, scale, flat))
    for i in range(len(z)):
        best = 0.0
        for k in range(6):
            d = np.linalg.norm((z[i] - inv_z[k]) * scale)
            if inv_a[k] == a[i] and d < delta:
                best = max(best, np.inf if d == 0 else (1.0 if flat else 0.02 / d))
        assert got[i] == pytest.approx(best, rel=1e-5), i
    assert np.isinf(got[0]) and np.isinf(got[1])
    assert 0 < np.sum((got > 0) & np.isfinite(got))  # some neighbours are penalized


def contact_hypotheses(rng, occ, n_contacts):
    """Collide random edges with the ground truth; build κ like the loop does."""
    dist = W.distance_field(GRID, jnp.asarray(occ))
    data = costs.empty_cost_data(GRID, n_contacts, 256, n_contacts)
    free = np.zeros(GRID.shape, bool)
    slot = 0
    for _ in range(200):
        if slot == n_contacts:
            break
        q0, q1, a = random_edges(rng, 1, step=0.2)
        hit, _ = W.edge_collision(GRID, dist, ROBOT, q0[0], q1[0], n_samples=16)
        if not bool(hit):
            free |= np.asarray(W.swept_volume(GRID, ROBOT, q0[0], q1[0]))
            continue
        ts = np.linspace(0, 1, 33)[1:]
        for t in ts:  # first contact
            q = (1 - t) * q0[0] + t * q1[0]
            sph = R.link_spheres(ROBOT, q)
            hits = np.asarray(W.spheres_hit(GRID, dist, sph, W.swept_margin(GRID)))
            if hits.any():
                break
        first = int(np.asarray(ROBOT.sphere_link)[hits].min())
        mask = chs.hypothesis_voxels(GRID, ROBOT, jnp.asarray(q), first, jnp.ones(GRID.shape, bool))
        assert np.any(np.asarray(mask) & occ)  # κ holds an occupied voxel
        data = chs.add_hypothesis(data, slot, mask, jax.random.key(slot))
        data = costs.add_invalid_edge(data, slot, jnp.zeros(6, jnp.int32) + slot, 0)
        slot += 1
    assert slot == n_contacts, slot
    return costs.subtract_free(data, jnp.asarray(free)), dist


@settings(max_examples=3, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(st.integers(0, 2**31 - 1))
def test_chs_and_cmax_never_prune_a_free_edge(seed):
    rng = np.random.default_rng(seed)
    occ = random_world(rng)
    data, dist = contact_hypotheses(rng, occ, 4)
    q0, q1, a = random_edges(rng, 256)
    hit, _ = W.edge_collision(GRID, dist, ROBOT, q0, q1, n_samples=4)
    free_edges = ~np.asarray(hit)
    assume(free_edges.sum() >= 5)  # a draw whose random world leaves almost no edge free
    z = jnp.asarray(rng.integers(10, 20, (256, 6)), jnp.int32)  # not the invalidated vertices
    for planner in ("chs", "cmax"):
        fn = jax.jit(PLANNERS.make(planner, GRID, ROBOT).make_edge_cost(
            resolution=np.full(6, 0.05)))
        c = np.asarray(fn(data, jnp.asarray(q0), jnp.asarray(q1), z, jnp.asarray(a)))
        assert np.all(np.isfinite(c[free_edges])), planner
        assert np.all(c >= np.linalg.norm(q1 - q0, axis=1) - 1e-6)  # heuristic stays admissible


def test_wunknown_can_prune_a_free_edge_from_a_noisy_contact():
    """A mislocalized contact voxel above the threshold blocks an edge that is free in truth."""
    rng = np.random.default_rng(5)
    q0, q1, a = random_edges(rng, 64)
    empty = W.distance_field(GRID, jnp.zeros(GRID.shape, bool))
    hit, _ = W.edge_collision(GRID, empty, ROBOT, q0, q1, n_samples=4)
    assert not np.asarray(hit).any()  # nothing is there: every edge is free in truth
    # the noisy estimate of some contact lands on the path of edge 0
    sph = np.asarray(R.link_spheres(ROBOT, q1[0]))
    idx = np.asarray(GRID.world_to_index(sph[:, :3]))
    inside = np.all((idx >= 0) & (idx < np.array(GRID.shape)), axis=1)
    assert inside.any()
    est = idx[np.argmax(inside)]
    estimate = np.zeros(GRID.shape, np.float32)
    estimate[tuple(est)] = 1.0
    data = costs.empty_cost_data(GRID, 0, 8, 1).replace(
        level_dist=costs.level_distance_fields(GRID, jnp.asarray(estimate), W.distance_field))
    fn = jax.jit(PLANNERS.make("wunknown", GRID, ROBOT).make_edge_cost())
    z = jnp.zeros((64, 6), jnp.int32)
    c = np.asarray(fn(data, jnp.asarray(q0), jnp.asarray(q1), z, jnp.asarray(a)))
    assert np.isinf(c[0])
    no_sets = data.replace(kappa_idx=jnp.zeros((0, 8, 3), jnp.int32),
                           kappa_valid=jnp.zeros((0, 8), bool), kappa_exact=jnp.zeros((0,), bool))
    c_dist = np.linalg.norm(q1[0] - q0[0])
    # With a (learned) predictor, CHS reads the map: biased, not pruned ...
    chs_fn = jax.jit(PLANNERS.make("chs", GRID, ROBOT).make_edge_cost(with_predictor=True))
    c_chs = np.asarray(chs_fn(no_sets, jnp.asarray(q0), jnp.asarray(q1), z, jnp.asarray(a)))
    assert np.isfinite(c_chs[0]) and c_chs[0] > c_dist
    # ... and vanilla CHS ignores it (paper, Results): beta applies only with a predictor.
    vanilla = jax.jit(PLANNERS.make("chs", GRID, ROBOT).make_edge_cost())
    c_van = np.asarray(vanilla(no_sets, jnp.asarray(q0), jnp.asarray(q1), z, jnp.asarray(a)))
    assert c_van[0] == pytest.approx(c_dist, rel=1e-6)


@pytest.mark.parametrize("planner, config", [("chs", chs.CHSConfig), ("cmax", cmax.CMAXConfig)])
def test_beta_enters_the_cost_linearly_and_only_with_a_predictor(planner, config):
    """Eq. 4's beta c_W term: without a predictor every beta gives the predictor-free cost (so
    the predictor-free rows do not depend on it, whatever the default); with one, the extra
    cost over beta 0 is beta times that of beta 1, and positive on an edge that sweeps Ŵ."""
    rng = np.random.default_rng(5)
    q0, q1, a = random_edges(rng, 32)
    sph = np.asarray(R.link_spheres(ROBOT, q1[0]))
    idx = np.asarray(GRID.world_to_index(sph[:, :3]))
    inside = np.all((idx >= 0) & (idx < np.array(GRID.shape)), axis=1)
    estimate = np.zeros(GRID.shape, np.float32)
    estimate[tuple(idx[np.argmax(inside)])] = 0.7  # below Ŵ's 0.8: biases, does not prune
    data = costs.empty_cost_data(GRID, 0, 8, 1).replace(
        level_dist=costs.level_distance_fields(GRID, jnp.asarray(estimate), W.distance_field))
    args = (data, jnp.asarray(q0), jnp.asarray(q1), jnp.zeros((32, 6), jnp.int32), jnp.asarray(a))

    def cost(beta, with_predictor):
        model = PLANNERS.make(planner, GRID, ROBOT, config=config(beta=beta))
        fn = model.make_edge_cost(with_predictor=with_predictor, resolution=np.full(6, 0.05))
        return np.asarray(jax.jit(fn)(*args))

    free = cost(0.0, False)
    for beta in (1.0, 3.0, config().beta):
        np.testing.assert_array_equal(cost(beta, False), free)
    base, one, three = cost(0.0, True), cost(1.0, True), cost(3.0, True)
    np.testing.assert_array_equal(base, free)
    assert one[0] > base[0]
    np.testing.assert_allclose(three - base, 3 * (one - base), rtol=1e-4, atol=1e-6)


def test_freespace_treats_unknown_as_free_and_contact_marks_as_occupied():
    """The free-space assumption on a partial map (unknown 0.5, one contact mark 1.0): an edge
    costs exactly its length unless its swept volume meets the mark (`edge_collision` against
    the mark alone, the reference), then it is pruned; Ŵ on the same map pays for the unknown
    voxels its edges sweep."""
    rng = np.random.default_rng(11)
    q0, q1, a = random_edges(rng, 64)
    sph = np.asarray(R.link_spheres(ROBOT, q1[0]))
    idx = np.asarray(GRID.world_to_index(sph[:, :3]))
    inside = np.all((idx >= 0) & (idx < np.array(GRID.shape)), axis=1)
    mark = np.zeros(GRID.shape, bool)
    mark[tuple(idx[np.argmax(inside)])] = True
    estimate = np.where(mark, 1.0, 0.5).astype(np.float32)
    data = costs.empty_cost_data(GRID, 0, 8, 1).replace(
        level_dist=costs.level_distance_fields(GRID, jnp.asarray(estimate), W.distance_field))
    z = jnp.zeros((64, 6), jnp.int32)
    args = (data, jnp.asarray(q0), jnp.asarray(q1), z, jnp.asarray(a))
    c_free = np.asarray(jax.jit(PLANNERS.make("freespace", GRID, ROBOT).make_edge_cost())(*args))
    c_w = np.asarray(jax.jit(PLANNERS.make("wunknown", GRID, ROBOT).make_edge_cost())(*args))
    hit, _ = W.edge_collision(GRID, W.distance_field(GRID, jnp.asarray(mark)), ROBOT, q0, q1,
                              n_samples=4)
    hit = np.asarray(hit)
    assert hit[0] and not hit.all()
    c_dist = np.linalg.norm(q1 - q0, axis=1)
    assert np.all(np.isinf(c_free[hit]))
    np.testing.assert_allclose(c_free[~hit], c_dist[~hit], rtol=1e-6)
    assert np.all(np.isinf(c_w[hit]))
    np.testing.assert_allclose(c_w[~hit], c_dist[~hit] * (1 + 0.3), rtol=1e-5)  # 0.5 > level 0.3


def test_known_occupancy_and_invalidated_edges_are_infinite():
    rng = np.random.default_rng(3)
    q0, q1, a = random_edges(rng, 16)
    sph = np.asarray(R.link_spheres(ROBOT, q1[0]))
    idx = np.asarray(GRID.world_to_index(sph[:, :3]))
    inside = np.all((idx >= 0) & (idx < np.array(GRID.shape)), axis=1)
    wall = np.zeros(GRID.shape, bool)
    wall[tuple(idx[np.argmax(inside)])] = True
    data = costs.empty_cost_data(GRID, 0, 8, 2).replace(known_dist=W.distance_field(GRID, jnp.asarray(wall)))
    z = jnp.asarray(np.arange(16)[:, None] * np.ones(6), jnp.int32)
    data = costs.add_invalid_edge(data, 0, z[3], a[3])
    fn = jax.jit(PLANNERS.make("cmax", GRID, ROBOT).make_edge_cost(resolution=np.full(6, 0.05)))
    c = np.asarray(fn(data, jnp.asarray(q0), jnp.asarray(q1), z, jnp.asarray(a)))
    assert np.isinf(c[0]) and np.isinf(c[3])


def test_bad_cost_config_is_a_clear_error():
    with pytest.raises(ValueError, match="unknown planner 'rrt'; registered: chs, cmax, freespace, wunknown"):
        PLANNERS.get("rrt")
    with pytest.raises(ValueError, match="alpha=-1: must be finite and >= 0"):
        chs.CHSConfig(alpha=-1)
    with pytest.raises(ValueError, match="occupied_threshold=0.75: must be one of"):
        PLANNERS.config("wunknown", occupied_threshold=0.75)
    with pytest.raises(ValueError, match="cmax_metric='manhattan': must be one of"):
        cmax.CMAXConfig(cmax_metric="manhattan")
    with pytest.raises(ValueError, match="needs the lattice resolution"):
        cmax.CMAX(GRID, ROBOT).make_edge_cost()
    with pytest.raises(TypeError, match="planner 'cmax' takes a CMAXConfig, got CHSConfig"):
        PLANNERS.make("cmax", GRID, ROBOT, config=chs.CHSConfig())
