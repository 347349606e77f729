import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from experiments.benchmarks.heuristic import GRID_STRETCH, geodesic_lower_bound


def test_free_space_geodesic_brackets_the_euclidean_distance():
    free = np.ones((9, 7, 5), bool)
    d = geodesic_lower_bound(free, 0.1, (4, 3, 2))
    cells = np.stack(np.meshgrid(*map(np.arange, free.shape), indexing="ij"), -1)
    euclid = 0.1 * np.linalg.norm(cells - np.array([4, 3, 2]), axis=-1)
    assert np.all(d <= euclid + 1e-9)                 # a lower bound of the true distance
    assert np.all(d * GRID_STRETCH >= euclid - 1e-9)  # and the 26-connected length is a path


def test_a_wall_forces_the_detour():
    free = np.ones((11, 11, 1), bool)
    free[5, :10, 0] = False  # wall with one gap at y = 10
    d = geodesic_lower_bound(free, 1.0, (0, 0, 0))
    assert np.isinf(d[5, 0, 0])
    # from (10, 0) the path must pass the gap at (5, 10): at least |(5,10)| + |(5,-10)|
    assert d[10, 0, 0] >= 2 * np.hypot(5, 10) / GRID_STRETCH - 1e-9
    assert d[10, 0, 0] > 10.0


def test_lever_arm_bounds_flange_motion():
    """h_bfs is admissible only if |dx_flange| <= max lever arm * sum |dq| (MuJoCo-independent:
    the robot's own forward kinematics on random motions)."""
    robot = robot_lib.ur10e()
    rng = np.random.default_rng(0)
    q0 = rng.uniform(-3, 3, (500, 6))
    dq = rng.normal(0, 0.05, (500, 6))
    p0 = np.asarray(robot_lib.flange_pose(robot, jnp.asarray(q0, jnp.float32))[..., :3, 3])
    p1 = np.asarray(robot_lib.flange_pose(robot, jnp.asarray(q0 + dq, jnp.float32))[..., :3, 3])
    bound = float(np.max(np.asarray(robot.lever_arm))) * np.abs(dq).sum(-1)
    assert np.all(np.linalg.norm(p1 - p0, axis=-1) <= bound + 1e-5)
