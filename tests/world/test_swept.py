import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree

from blindjax.robot import link_spheres, ur10e
from blindjax.world import (
    VoxelGrid,
    distance_field,
    edge_collision,
    lever_arms,
    n_samples,
    robot_voxels,
    sphere_count,
    sphere_voxels,
    spheres_hit,
    spheres_hit_fields,
    swept_count,
    swept_volume,
)

ROBOT = ur10e()
_fk = jax.jit(lambda q: link_spheres(ROBOT, q))
SMALL = VoxelGrid.create((-0.2, -0.3, -0.1), (24, 30, 20), 0.02)
FULL = VoxelGrid.create((-1.52, -1.52, -1.52), (38, 38, 38), 0.08)
COARSE = VoxelGrid.create((-1.5, -1.5, -1.5), (20, 20, 20), 0.15)


def _centres(grid):
    ax = [float(grid.origin[i]) + (np.arange(n) + 0.5) * grid.voxel_size
          for i, n in enumerate(grid.shape)]
    return np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3)


def _balls(grid, centres, radii):
    """bool grid: voxel centres within radius of any ball (dense reference via a k-d tree)."""
    mask = np.zeros(int(np.prod(grid.shape)), bool)
    hits = cKDTree(_centres(grid)).query_ball_point(centres, radii)
    for h in hits:
        mask[h] = True
    return mask.reshape(grid.shape)


def _lattice(grid, c):
    o = np.asarray(grid.origin, np.float64)
    g = np.floor((c - o) / grid.voxel_size)
    return o + (g + 0.5) * grid.voxel_size


def _random_spheres(rng, n, lo=-0.3, hi=0.35):
    c = rng.uniform(lo, hi, (n, 3))
    r = rng.uniform(0.0, 0.09, n)
    return np.concatenate([c, r[:, None]], -1).astype(np.float32)


def _random_q(rng, n):
    lo, hi = np.asarray(ROBOT.q_min), np.asarray(ROBOT.q_max)
    return rng.uniform(np.maximum(lo, -np.pi), np.minimum(hi, np.pi), (n, 6)).astype(np.float32)


def _lattice_edges(rng, n, step=0.2):
    q0 = _random_q(rng, n)
    dq = np.zeros_like(q0)
    dq[np.arange(n), rng.integers(0, 6, n)] = rng.choice([-step, step], n)
    return q0, q0 + dq


# ---- core, on raw spheres -------------------------------------------------------------------

@pytest.mark.parametrize("margin", [0.0, 0.005])
def test_sphere_voxels_follow_rule(margin):
    rng = np.random.default_rng(0)
    s = _random_spheres(rng, 12).astype(np.float64)
    got = np.asarray(sphere_voxels(SMALL, s.astype(np.float32), margin))
    v = _centres(SMALL)
    g = _lattice(SMALL, s[:, :3])
    lhs = np.linalg.norm(v[:, None] - g[None], axis=-1)
    rhs = s[:, 3] + np.linalg.norm(s[:, :3] - g, axis=-1) + margin
    ref = (lhs <= rhs).any(-1).reshape(SMALL.shape)
    tie = (np.abs(lhs - rhs) < 1e-5).any(-1).reshape(SMALL.shape)
    assert ref.sum() > 100 and np.all((got == ref) | tie)
    inside = (np.linalg.norm(v[:, None] - s[None, :, :3], axis=-1) <= s[:, 3]).any(-1)
    assert np.all(got.reshape(-1)[inside])


def test_sphere_voxels_batched():
    rng = np.random.default_rng(1)
    s = np.stack([_random_spheres(rng, 5) for _ in range(6)]).reshape(2, 3, 5, 4)
    got = np.asarray(jax.jit(lambda x: sphere_voxels(SMALL, x, 0.0, max_radius=0.09))(s))
    assert got.shape == (2, 3) + SMALL.shape
    np.testing.assert_array_equal(got[1, 2], sphere_voxels(SMALL, s[1, 2]))


def test_spheres_hit_exact_inside_sound_outside():
    rng = np.random.default_rng(2)
    occ = rng.random(SMALL.shape) < 0.006
    df = distance_field(SMALL, occ)
    lo = np.asarray(SMALL.origin)
    hi = lo + np.asarray(SMALL.shape) * SMALL.voxel_size
    inner = _random_spheres(rng, 200, lo + 1e-3, hi - 1e-3)
    outer = _random_spheres(rng, 200, lo - 0.3, hi + 0.3)
    for spheres, exact in ((inner, True), (outer, False)):
        hit = np.asarray(spheres_hit(SMALL, df, spheres, 0.005))
        each = np.asarray(sphere_voxels(SMALL, spheres[:, None], 0.005))
        truth = (each & occ).any(axis=(1, 2, 3))
        assert truth.sum() > 10 and (~truth).sum() > 10
        if exact:
            np.testing.assert_array_equal(hit, truth)
        else:
            assert np.all(hit | ~truth)
    far = np.array([[3.0, 3.0, 3.0, 0.05]], np.float32)
    assert not np.asarray(spheres_hit(SMALL, distance_field(SMALL, np.ones(SMALL.shape, bool)),
                                      far)).any()


def test_spheres_hit_fields_matches_the_dense_voxel_sets_of_each_field():
    rng = np.random.default_rng(5)
    occs = [rng.random(SMALL.shape) < p for p in (0.002, 0.006, 0.02)]
    fields = jnp.stack([distance_field(SMALL, o) for o in occs], axis=-1)
    lo = np.asarray(SMALL.origin)
    hi = lo + np.asarray(SMALL.shape) * SMALL.voxel_size
    spheres = _random_spheres(rng, 150, lo + 1e-3, hi - 1e-3)
    got = np.asarray(spheres_hit_fields(SMALL, fields, spheres, 0.005))
    each = np.asarray(sphere_voxels(SMALL, spheres[:, None], 0.005))
    truth = np.stack([(each & o).any(axis=(1, 2, 3)) for o in occs], axis=-1)
    assert got.shape == (150, 3) and 10 < truth.sum() < truth.size - 10
    np.testing.assert_array_equal(got, truth)
    with pytest.raises(ValueError, match="dist_fields must have shape"):
        spheres_hit_fields(SMALL, fields[..., 0], spheres)


def test_sphere_count_matches_dense():
    rng = np.random.default_rng(3)
    s = _random_spheres(rng, 8)
    dense = np.asarray(sphere_voxels(SMALL, s, 0.005))
    kappa = np.concatenate([np.argwhere(dense)[:30], rng.integers(-3, 32, (30, 3))]).astype(np.int32)
    kappa = np.unique(kappa, axis=0)
    valid = rng.random(len(kappa)) < 0.8
    inside = np.all((kappa >= 0) & (kappa < SMALL.shape), -1)
    mask = np.zeros(SMALL.shape, bool)
    mask[tuple(kappa[valid & inside].T)] = True
    assert int(sphere_count(SMALL, s, 0.005, kappa, valid)) == (dense & mask).sum() > 0


# ---- robot ---------------------------------------------------------------------------------

def test_lever_arms_bound_sphere_speed():
    arms = lever_arms(ROBOT)
    q = _random_q(np.random.default_rng(4), 64)
    jac = jax.jit(jax.vmap(jax.jacfwd(lambda x: link_spheres(ROBOT, x)[:, :3])))(jnp.asarray(q))
    speed = np.linalg.norm(np.asarray(jac), axis=2)  # (B, S, 6)
    assert np.all(speed <= arms.T[None] + 1e-5)
    assert np.all(arms.max(axis=1)[:5] > 0.1)


def test_n_samples_bounds_travel():
    rng = np.random.default_rng(5)
    q0 = _random_q(rng, 8)
    q1 = q0 + rng.uniform(-0.3, 0.3, q0.shape).astype(np.float32)
    s = np.linspace(0.0, 1.0, 4097)
    path = q0[:, None] + s[:, None] * (q1 - q0)[:, None]
    c = np.asarray(_fk(path))[..., :3].astype(np.float64)
    arc = np.concatenate([np.zeros((8, 1, c.shape[2])),
                          np.cumsum(np.linalg.norm(np.diff(c, axis=1), axis=-1), axis=1)], 1)
    for i, (a, b) in enumerate(zip(q0, q1)):
        t = n_samples(ROBOT, SMALL, a, b)
        k = np.arange(t + 1) / t
        at_k = np.stack([np.interp(k, s, arc[i, :, j]) for j in range(arc.shape[2])], -1)
        assert np.diff(at_k, axis=0).max() <= 0.01
    assert n_samples(ROBOT, SMALL, q0, q1) == max(n_samples(ROBOT, SMALL, a, b)
                                                  for a, b in zip(q0, q1))
    assert n_samples(ROBOT, SMALL, q0[0], q0[0]) == 1


def _reference_sweep(grid, a, b, t):
    """Voxel centres inside the true spheres, finely sampled over s in [1/(2T), 1]."""
    s = np.linspace(0.5 / t, 1.0, 8 * t + 1)
    sph = np.asarray(_fk(a + s[:, None] * (b - a))).reshape(-1, 4).astype(float)
    return _balls(grid, sph[:, :3], np.maximum(sph[:, 3] - 1e-5, 0.0))


def _allowed(grid, a, b, t):
    """Voxels within r + 2|c - g| + voxel_size / 4 of a sample sphere (the rule's inflation)."""
    k = np.arange(1, t + 1) / t
    sph = np.asarray(_fk(a + k[:, None] * (b - a))).reshape(-1, 4).astype(float)
    cg = np.linalg.norm(sph[:, :3] - _lattice(grid, sph[:, :3]), axis=-1)
    return _balls(grid, sph[:, :3], sph[:, 3] + 2 * cg + grid.voxel_size / 4 + 1e-5)


@pytest.mark.parametrize("seed", range(2))
def test_swept_volume_vs_dense_reference(seed):
    rng = np.random.default_rng(seed)
    q0, q1 = _random_q(rng, 1)[0], None
    q1 = q0 + rng.uniform(-0.25, 0.25, 6).astype(np.float32)
    mid = np.asarray(_fk(q0))[-10, :3]
    grid = VoxelGrid.create(mid - 0.45, (45, 45, 45), 0.02)
    t = n_samples(ROBOT, grid, q0, q1)
    got = np.asarray(swept_volume(grid, ROBOT, q0, q1))
    ref = _reference_sweep(grid, q0, q1, t)
    assert ref.sum() > 1000
    assert not np.any(ref & ~got), "a voxel inside the true swept spheres is missing"
    assert not np.any(got & ~_allowed(grid, q0, q1, t)), "a voxel beyond the inflation bound"


def test_robot_voxels_vs_dense_reference():
    q = _random_q(np.random.default_rng(6), 1)[0]
    got = np.asarray(robot_voxels(FULL, ROBOT, q))
    sph = np.asarray(_fk(q)).astype(float)
    ref = _balls(FULL, sph[:, :3], np.maximum(sph[:, 3] - 1e-5, 0))
    cg = np.linalg.norm(sph[:, :3] - _lattice(FULL, sph[:, :3]), axis=-1)
    allowed = _balls(FULL, sph[:, :3], sph[:, 3] + 2 * cg + 1e-5)
    assert ref.sum() > 0 and not np.any(ref & ~got) and not np.any(got & ~allowed)


def _scene(rng, grid, density):
    occ = rng.random(grid.shape) < density
    return occ, distance_field(grid, occ)


def test_edge_collision_matches_swept_volume():
    rng = np.random.default_rng(7)
    occ, df = _scene(rng, FULL, 0.002)
    q0, q1 = _lattice_edges(rng, 24)
    t = n_samples(ROBOT, FULL, q0, q1)
    hit, first = (np.asarray(x) for x in edge_collision(FULL, df, ROBOT, q0, q1, t))
    swept = np.asarray(swept_volume(FULL, ROBOT, q0, q1, t))
    np.testing.assert_array_equal(hit, (swept & occ).any(axis=(1, 2, 3)))
    assert 2 <= hit.sum() <= 22
    k = np.arange(1, t + 1, dtype=np.float32) / t
    qk = (1 - k[:, None, None]) * q0 + k[:, None, None] * q1
    per_sample = np.asarray(sphere_voxels(FULL, _fk(qk), FULL.voxel_size / 4))
    meets = (per_sample & occ).any(axis=(2, 3, 4))  # (T, B)
    want = np.where(meets.any(0), k[np.argmax(meets, 0)], np.inf)
    np.testing.assert_array_equal(first, want.astype(np.float32))


def test_edge_collision_sound_on_partial_grid():
    rng = np.random.default_rng(8)
    occ, df = _scene(rng, SMALL, 0.01)
    q0, q1 = _lattice_edges(rng, 8, 0.1)
    t = n_samples(ROBOT, SMALL, q0, q1)
    hit = np.asarray(edge_collision(SMALL, df, ROBOT, q0, q1, t)[0])
    truth = (np.asarray(swept_volume(SMALL, ROBOT, q0, q1, t)) & occ).any(axis=(1, 2, 3))
    assert truth.sum() > 0 and np.all(hit | ~truth)


def test_swept_count_matches_dense():
    rng = np.random.default_rng(9)
    q0, q1 = _lattice_edges(rng, 6, 0.3)
    t = n_samples(ROBOT, FULL, q0, q1)
    swept = np.asarray(swept_volume(FULL, ROBOT, q0, q1, t))
    kappa = np.concatenate([np.argwhere(swept[0])[::7][:60], rng.integers(-2, 62, (60, 3))])
    kappa = np.unique(kappa, axis=0).astype(np.int32)
    valid = rng.random(len(kappa)) < 0.85
    inside = np.all((kappa >= 0) & (kappa < FULL.shape), -1)
    mask = np.zeros(FULL.shape, bool)
    mask[tuple(kappa[valid & inside].T)] = True
    got = np.asarray(swept_count(FULL, ROBOT, q0, q1, t, kappa, valid))
    assert got.dtype == np.int32 and got[0] > 0
    np.testing.assert_array_equal(got, (swept & mask).sum(axis=(1, 2, 3)))


def test_jit_vmap_and_batch_of_one():
    rng = np.random.default_rng(10)
    q0, q1 = _lattice_edges(rng, 5)
    t = n_samples(ROBOT, COARSE, q0, q1)
    occ = rng.random((3,) + COARSE.shape) < 0.001
    dfs = jax.vmap(lambda o: distance_field(COARSE, o))(occ)
    origins = jnp.asarray(COARSE.origin) + jnp.array([[0.0, 0, 0], [0.013, -0.02, 0.04],
                                                    [-0.1, 0.2, 0.0]])
    grids = jax.vmap(lambda o: COARSE.replace(origin=o))(origins)
    edge = jax.jit(lambda g, d, a, b: edge_collision(g, d, ROBOT, a, b, t))
    hit, first = jax.vmap(edge, in_axes=(0, 0, None, None))(grids, dfs, q0, q1)
    assert hit.shape == (3, 5) and first.shape == (3, 5) and first.dtype == jnp.float32
    for i in range(3):
        g = VoxelGrid.create(np.asarray(origins[i]), COARSE.shape, COARSE.voxel_size)
        h, f = edge_collision(g, dfs[i], ROBOT, q0, q1, t)
        np.testing.assert_array_equal(hit[i], h)
        np.testing.assert_array_equal(first[i], f)
        h1, f1 = edge(g, dfs[i], q0[2:3], q1[2:3])
        assert h1.shape == (1,) and h1[0] == h[2] and f1[0] == f[2]
    sv = swept_volume(COARSE, ROBOT, q0[:4].reshape(2, 2, 6), q1[:4].reshape(2, 2, 6), t)
    assert sv.shape == (2, 2) + COARSE.shape
    np.testing.assert_array_equal(sv[1, 0], swept_volume(COARSE, ROBOT, q0[2], q1[2], t))
    assert robot_voxels(COARSE, ROBOT, q0[:2]).shape == (2,) + COARSE.shape
    hit_b, _ = edge_collision(COARSE, dfs[0], ROBOT, q0[0], q1[:3], t)
    assert hit_b.shape == (3,)


def test_validation_names_values():
    df = jnp.zeros(FULL.shape)
    q = np.zeros(6)
    with pytest.raises(ValueError, match=r"q0 must have shape \(\.\.\., 6\), got \(5,\)"):
        edge_collision(FULL, df, ROBOT, np.zeros(5), q, 2)
    with pytest.raises(ValueError, match="dist_field has shape .* but grid has shape"):
        edge_collision(FULL, jnp.zeros((4, 4, 4)), ROBOT, q, q, 2)
    with pytest.raises(ValueError, match="vmap"):
        edge_collision(FULL, jnp.zeros((2,) + FULL.shape), ROBOT, q, q, 2)
    with pytest.raises(ValueError, match=r"q0 \(2, 6\) and q1 \(3, 6\) do not broadcast"):
        swept_volume(FULL, ROBOT, np.zeros((2, 6)), np.zeros((3, 6)), 2)
    with pytest.raises(ValueError, match="q1 has a non-finite value nan"):
        swept_volume(FULL, ROBOT, q, np.full(6, np.nan))
    with pytest.raises(ValueError, match="n_samples must be a positive integer, got 0"):
        swept_volume(FULL, ROBOT, q, q, 0)
    with pytest.raises(ValueError, match="kappa"):
        swept_count(FULL, ROBOT, q, q, 1, np.zeros((4, 3), np.int32), np.ones(3, bool))
    with pytest.raises(ValueError, match="negative radius -0.1"):
        sphere_voxels(FULL, np.array([[0, 0, 0, -0.1]]))
    with pytest.raises(ValueError, match="max_radius"):
        jax.jit(lambda s: sphere_voxels(FULL, s))(jnp.zeros((2, 4)))
