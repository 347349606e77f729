"""The geometric executor against hand-built scenes and a brute-force numpy collision check."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import blindjax.robot as R
from blindjax import world as W
from blindjax.sim.geometric import ExecutionConfig, make_executor, trapezoid_time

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


def test_contact_on_the_wrist_at_the_pipe_then_retract(pipe_scene):
    path, occ = pipe_scene
    execute = jax.jit(make_executor(GRID, ROBOT, ExecutionConfig(contact_noise_m=0.0)))
    dist = W.distance_field(GRID, jnp.asarray(occ))
    ex = execute(jnp.asarray(path), jnp.int32(len(path)), dist, jax.random.key(0))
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
    assert int(ex.contact_link) >= 4
    p = np.asarray(ex.contact_point)
    gap = np.hypot(p[0] - 0.7, p[2] + 0.1) - 0.02
    assert gap < 0.04
    # the certified-free voxels hold no obstacle
    assert not np.any(np.asarray(ex.free) & occ)
    assert np.asarray(ex.free).sum() > 100


def test_free_path_reaches_and_noise_moves_the_estimate(pipe_scene):
    path, occ = pipe_scene
    execute = jax.jit(make_executor(GRID, ROBOT, ExecutionConfig()))
    empty = W.distance_field(GRID, jnp.zeros(GRID.shape, bool))
    ex = execute(jnp.asarray(path), jnp.int32(len(path)), empty, jax.random.key(0))
    assert bool(ex.reached) and int(ex.n_done) == len(path) - 1
    np.testing.assert_allclose(np.asarray(ex.q_end), path[-1], atol=1e-6)
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    np.testing.assert_allclose(float(ex.path_length), length, rtol=1e-5)
    np.testing.assert_allclose(float(ex.exec_s), float(trapezoid_time(length, 0.3, 1.0)), rtol=1e-5)
    dist = W.distance_field(GRID, jnp.asarray(occ))
    ests = [np.asarray(execute(jnp.asarray(path), jnp.int32(len(path)), dist,
                               jax.random.key(k)).estimate_point) for k in range(8)]
    spread = np.std(np.array(ests), axis=0)
    assert 0.003 < spread.max() < 0.08  # 3 cm noise, projected back onto the surface


def test_trapezoid_matches_closed_form():
    # long move: cruise at v; short move: triangle
    assert float(trapezoid_time(3.0, 0.3, 1.0)) == pytest.approx(3.0 / 0.3 + 0.3)
    assert float(trapezoid_time(0.04, 0.3, 1.0)) == pytest.approx(2 * np.sqrt(0.04))
