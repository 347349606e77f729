"""The geometric backend and the oracle localizer against hand-built scenes and a brute-force
numpy collision check."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import blindjax.robot as R
from blindjax import contact, sim
from blindjax import world as W
from blindjax.sim.geometric import GeometricWorld, trapezoid_time
from blindjax.stages import BACKENDS, LOCALIZERS

ROBOT = R.ur10e()
GRID = W.VoxelGrid.create([0.2, -0.64, -0.6], (48, 64, 48))


def brute_hits(q, occ):
    """Does configuration q's voxel set (swept margin) meet occ? numpy, every voxel centre."""
    sph = np.asarray(R.link_spheres(ROBOT, q), np.float64)
    vs = GRID.voxel_size
    origin = np.asarray(GRID.origin, np.float64)
    centres = np.stack(np.meshgrid(*[np.arange(n) for n in GRID.shape], indexing="ij"), -1)
    occ_c = origin + (centres[np.asarray(occ)] + 0.5) * vs
    for c, r in zip(sph[:, :3], sph[:, 3]):
        g = origin + (np.floor((c - origin) / vs) + 0.5) * vs
        reach = r + np.linalg.norm(c - g) + vs / 4
        if len(occ_c) and np.min(np.linalg.norm(occ_c - g, axis=1)) <= reach + 1e-6:
            return True
    return False


@pytest.fixture(scope="module")
def pipe_scene():
    # the flange moves along +x at constant height; a horizontal pipe crosses its way
    q_a = R.solve_ik(ROBOT, [0.45, 0.0, -0.1], [1, 0, 0], jax.random.key(0))[0]
    targets = np.linspace(0.45, 0.9, 12)
    path = [q_a]
    for x in targets[1:]:
        sols = R.solve_ik(ROBOT, [x, 0.0, -0.1], [1, 0, 0], jax.random.key(1), n_seeds=64)
        path.append(sols[np.argmin(np.linalg.norm(sols - path[-1], axis=1))])
    path = np.array(path, np.float32)
    pipe = W.capsule([0.7, -0.4, -0.1], [0.7, 0.4, -0.1], 0.02)
    occ = np.asarray(W.rasterize(GRID, pipe))
    return path, occ


BACKEND = BACKENDS.make("geometric", GRID, ROBOT)


def execute(path, dist, key=0):
    """One scene through the batched backend (B = 1), the record unbatched."""
    ex = BACKEND(jnp.asarray(path)[None], jnp.array([len(path)], jnp.int32),
                 GeometricWorld(true_dist=dist[None]), jax.random.key(key)[None])
    return jax.tree.map(lambda x: x[0], ex)


def test_contact_on_the_wrist_at_the_pipe_then_retract(pipe_scene):
    path, occ = pipe_scene
    dist = W.distance_field(GRID, jnp.asarray(occ))
    ex = execute(path, dist)
    assert bool(ex.contact) and not bool(ex.reached)
    e = int(ex.failed_edge)
    # brute force: edges before e are free at all their samples, edge e is not
    for i in range(e):
        for t in (0.25, 0.5, 0.75, 1.0):
            assert not brute_hits((1 - t) * path[i] + t * path[i + 1], occ)
    assert any(brute_hits((1 - t) * path[e] + t * path[e + 1], occ) for t in (0.25, 0.5, 0.75, 1.0))
    np.testing.assert_allclose(np.asarray(ex.q_end), path[e], atol=1e-6)  # retracted
    assert int(ex.n_done) == e
    # the flange/wrist leads the motion: contact on a wrist link, within 4 cm of the pipe surface
    assert int(ex.truth.contact_link) >= 4 and int(ex.truth.first_link) >= 4
    p = np.asarray(ex.truth.contact_point)
    gap = np.hypot(p[0] - 0.7, p[2] + 0.1) - 0.02
    assert gap < 0.04
    # the certified-free voxels hold no obstacle
    assert not np.any(np.asarray(ex.free) & occ)
    assert np.asarray(ex.free).sum() > 100
    # the geometric backend has no joint signals
    assert ex.signals.tau.shape == (0, 6)


def test_certified_free_is_the_brute_force_stamp_of_the_last_two_samples(pipe_scene):
    """world.certified_free against a numpy stamp of every voxel centre: the voxels within
    r + |c - g| + voxel/4 of the nearest voxel centre g of each sphere of the last two samples
    (t = 3/4, 1) of each completed edge. The path runs at y = 0, a voxel face of this grid,
    so g is computed in float32 as the rule's implementation does (float64 puts a centre at
    y = -2e-9 into the other voxel)."""
    path, _ = pipe_scene
    got = np.asarray(W.certified_free(GRID, ROBOT, jnp.asarray(path), 3, n_samples=4))
    vs, origin = GRID.voxel_size, np.asarray(GRID.origin, np.float64)
    centres = np.asarray(GRID.centers(), np.float64).reshape(-1, 3)
    want = np.zeros(len(centres), bool)
    for e in range(3):
        for t in (0.75, 1.0):
            sph32 = np.asarray(R.link_spheres(ROBOT, (1 - t) * path[e] + t * path[e + 1]))
            idx = np.floor((sph32[:, :3] - origin.astype(np.float32)) / np.float32(vs))
            sph = sph32.astype(np.float64)
            g = origin + (idx + 0.5) * vs
            reach = sph[:, 3] + np.linalg.norm(sph[:, :3] - g, axis=-1) + vs / 4
            d = np.linalg.norm(centres[:, None] - g[None], axis=-1)
            want |= np.any(d <= reach + 1e-6, axis=-1)
    np.testing.assert_array_equal(got, want.reshape(GRID.shape))


def test_free_path_reaches_and_noise_moves_the_estimate(pipe_scene):
    path, occ = pipe_scene
    empty = W.distance_field(GRID, jnp.zeros(GRID.shape, bool))
    ex = execute(path, empty)
    assert bool(ex.reached) and int(ex.n_done) == len(path) - 1
    np.testing.assert_allclose(np.asarray(ex.q_end), path[-1], atol=1e-6)
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    np.testing.assert_allclose(float(ex.path_length), length, rtol=1e-5)
    np.testing.assert_allclose(float(ex.exec_s), float(trapezoid_time(length, 0.3, 1.0)), rtol=1e-5)
    dist = W.distance_field(GRID, jnp.asarray(occ))
    ex = execute(path, dist)
    oracle = LOCALIZERS.make("oracle", GRID, ROBOT)
    batch = jax.tree.map(lambda x: jnp.stack([x] * 8), ex)
    est = oracle(batch, jnp.zeros((8,) + GRID.shape, bool), jax.random.split(jax.random.key(0), 8))
    ests = np.asarray(est.point)
    spread = np.std(ests, axis=0)
    assert 0.003 < spread.max() < 0.08  # 3 cm noise, projected back onto the surface
    # each estimate is a surface sample of the robot at q_col, its link and normal with it
    pts, normals = (np.asarray(a) for a in R.surface_points(ROBOT, ex.q_col))
    for p, link, n in zip(ests, np.asarray(est.link), np.asarray(est.normal)):
        i = np.argmin(np.linalg.norm(pts - p, axis=1))
        assert np.linalg.norm(pts[i] - p) < 1e-6
        assert link == int(ROBOT.surface_link[i]) and np.allclose(n, normals[i], atol=1e-6)
    assert np.all(np.asarray(est.valid)) and np.all(np.asarray(est.first_link) == ex.truth.first_link)
    # without noise the oracle returns the true point
    exact = LOCALIZERS.make("oracle", GRID, ROBOT, config=contact.OracleConfig(noise_m=0.0))
    e0 = exact(batch, jnp.zeros((8,) + GRID.shape, bool), jax.random.split(jax.random.key(0), 8))
    np.testing.assert_allclose(np.asarray(e0.point[0]), np.asarray(ex.truth.contact_point),
                               atol=1e-6)


def test_unknown_stage_names_are_clear_errors():
    with pytest.raises(ValueError, match="unknown backend 'mujoco'; registered: geometric"):
        BACKENDS.make("mujoco", GRID, ROBOT)
    with pytest.raises(ValueError, match="unknown contact localizer 'kalman'; registered: "
                                         "(cpf, oracle|oracle, cpf)"):
        LOCALIZERS.make("kalman", GRID, ROBOT)
    with pytest.raises(ValueError, match="joint_speed=-1.0: must be > 0"):
        sim.GeometricConfig(joint_speed=-1.0)


def test_trapezoid_matches_closed_form():
    # long move: cruise at v; short move: triangle
    assert float(trapezoid_time(3.0, 0.3, 1.0)) == pytest.approx(3.0 / 0.3 + 0.3)
    assert float(trapezoid_time(0.04, 0.3, 1.0)) == pytest.approx(2 * np.sqrt(0.04))
