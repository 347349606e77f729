"""The MJX backend against hand-built scenes: the pipe crossing of tests/sim/test_geometric.py
(closed-form pipe geometry, the geometric backend's voxel verdict, trapezoid timing), and its
settings / input errors. One backend is compiled for the module (~2 min on the 2-core CPU)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import blindjax.robot as R
from blindjax import world as W
from blindjax.errors import ConfigError
from blindjax.sim.geometric import GeometricWorld, trapezoid_time
from blindjax.sim.mjx import MjxConfig, MjxWorld
from blindjax.sim.mjx_scene import SlotCounts, scene_geoms
from blindjax.stages import BACKENDS

ROBOT = R.ur10e()
GRID = W.VoxelGrid.create([0.2, -0.64, -0.6], (48, 64, 48))
PIPE = dict(x=0.7, z=-0.1, radius=0.02)
CONFIG = MjxConfig(box_slots=2, capsule_slots=2, cylinder_slots=1)


def pipe_path():
    # the flange moves along +x at constant height; a horizontal pipe crosses its way
    q_a = R.solve_ik(ROBOT, [0.45, 0.0, -0.1], [1, 0, 0], jax.random.key(0))[0]
    path = [q_a]
    for x in np.linspace(0.45, 0.9, 12)[1:]:
        sols = R.solve_ik(ROBOT, [x, 0.0, -0.1], [1, 0, 0], jax.random.key(1), n_seeds=64)
        path.append(sols[np.argmin(np.linalg.norm(sols - path[-1], axis=1))])
    return np.array(path, np.float32)


class _Scenes:
    """What `world_of` reads of a `Scenes` batch."""

    def __init__(self, prims, domain="test"):
        self.primitives, self.domain = prims, domain


def batch(*prims):
    return jax.tree.map(lambda *x: jnp.stack(x), *[W.pad(p, 2) for p in prims])


@pytest.fixture(scope="module")
def runs():
    path = pipe_path()
    pipe = W.capsule([PIPE["x"], -0.4, PIPE["z"]], [PIPE["x"], 0.4, PIPE["z"]], PIPE["radius"])
    far = W.capsule([5.0, -0.4, 5.0], [5.0, 0.4, 5.0], 0.02)  # out of reach: no obstacle
    backend = BACKENDS.make("mjx", GRID, ROBOT, config=CONFIG)
    world = backend.world_of(_Scenes(batch(pipe, far)))
    paths = np.stack([path, path])
    ex = backend(paths, np.array([len(path)] * 2, np.int32), world,
                 jax.random.split(jax.random.key(0), 2))
    return path, pipe, jax.tree.map(np.asarray, ex)


@pytest.mark.slow
def test_contact_at_the_pipe_is_detected_stopped_and_retracted(runs):
    path, pipe, ex = runs
    assert ex.contact[0] and not ex.reached[0]
    e = int(ex.failed_edge[0])
    # the voxel model is conservative (inflated spheres, half-voxel rasterization): the
    # geometric backend meets the pipe on the same edge or earlier
    geo = BACKENDS.make("geometric", GRID, ROBOT)
    dist = W.distance_field(GRID, W.rasterize(GRID, pipe))
    g = geo(jnp.asarray(path)[None], jnp.array([len(path)], jnp.int32),
            GeometricWorld(true_dist=dist[None]), jax.random.key(0)[None])
    assert int(g.failed_edge[0]) <= e <= int(g.failed_edge[0]) + 2
    assert int(ex.n_done[0]) == e
    np.testing.assert_allclose(ex.q_end[0], path[e], atol=1e-6)
    # the true contact: on the wrist, on the pipe's surface (closed form), detected within
    # 50 ms of the first touch
    p = ex.truth.contact_point[0]
    gap = np.hypot(p[0] - PIPE["x"], p[2] - PIPE["z"]) - PIPE["radius"]
    assert abs(gap) < 0.01, gap
    assert ex.truth.contact_link[0] >= 4 and ex.truth.first_link[0] >= 4
    assert 0.0 <= ex.truth.detection_delay_s[0] < 0.05
    # q_col lies on edge e (the arm tracks its reference within a few mrad)
    d0, d1 = path[e], path[e + 1]
    u = np.clip(np.dot(ex.q_col[0] - d0, d1 - d0) / np.dot(d1 - d0, d1 - d0), 0, 1)
    assert np.linalg.norm(ex.q_col[0] - (d0 + u * (d1 - d0))) < 0.01
    # the window ends at rest, pressing on the pipe: the residual is over the threshold
    sig = ex.signals
    assert sig.residual.shape == (2, CONFIG.window, 6)
    assert np.all(np.diff(sig.t[0]) > 0)
    assert np.abs(sig.qd[0, -1]).max() < 0.02
    assert np.any(np.abs(sig.residual[0, -1]) > np.asarray(CONFIG.threshold))
    # certified-free voxels hold no pipe
    assert not np.any(ex.free[0] & np.asarray(W.rasterize(GRID, pipe)))


@pytest.mark.slow
def test_free_path_runs_to_its_end_at_the_trapezoid_time(runs):
    path, _, ex = runs
    assert ex.reached[1] and not ex.contact[1]
    assert int(ex.n_done[1]) == len(path) - 1 and int(ex.failed_edge[1]) == -1
    np.testing.assert_allclose(ex.q_end[1], path[-1], atol=1e-6)
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    np.testing.assert_allclose(ex.path_length[1], length, rtol=1e-4)
    want = float(trapezoid_time(length, CONFIG.joint_speed, CONFIG.joint_accel)) + CONFIG.settle_s
    assert abs(float(ex.exec_s[1]) - want) < 0.05
    assert ex.truth.first_link[1] == 99 and ex.truth.detection_delay_s[1] == -1.0
    # every edge's swept volume certified: the geometric backend's free set on an empty grid
    free = W.certified_free(GRID, ROBOT, jnp.asarray(path), len(path) - 1)
    np.testing.assert_array_equal(ex.free[1], np.asarray(free))


def test_bad_inputs_and_settings_are_clear_errors():
    with pytest.raises(ConfigError, match="stop_accel"):
        MjxConfig(stop_accel=0.0)
    with pytest.raises(ConfigError, match="noise_nm"):
        MjxConfig(noise_nm=(-1.0,) * 6)
    with pytest.raises(ConfigError, match="gain"):
        MjxConfig(gain=(5000.0,) * 6)
    three_boxes = W.box(np.zeros((3, 3)), None, np.full((3, 3), 0.1))
    with pytest.raises(ValueError, match=r"scene 0 of test has 3 box geoms but the MJX model "
                                         r"has 2 box slots"):
        scene_geoms(jax.tree.map(lambda x: x[None], three_boxes), SlotCounts(2, 1, 1), "test")
    backend = BACKENDS.make("mjx", GRID, ROBOT, config=CONFIG)  # input checks run before any compile
    world = MjxWorld(geoms=None)
    paths = np.zeros((1, 4, 6), np.float32)
    keys = jax.random.split(jax.random.key(0), 1)
    bad = paths.copy()
    bad[0, 2, 3] = np.inf
    with pytest.raises(ValueError, match=r"paths has a non-finite value inf at index \(0, 2, 3\)"):
        backend(bad, np.array([4]), world, keys)
    with pytest.raises(ValueError, match=r"paths must have shape \(B, L >= 2, 6\)"):
        backend(paths[..., :5], np.array([4]), world, keys)
    with pytest.raises(ValueError, match=r"n_vertices must lie in \[0, 4\]"):
        backend(paths, np.array([7]), world, keys)
