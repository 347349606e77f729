"""IK solutions checked with MuJoCo's forward kinematics of the generated MJCF."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import blindjax.robot as R
from blindjax.robot.mjcf import mjcf_xml

ROBOT = R.ur10e()


@pytest.mark.parametrize("target", [[0.8, 0.0, -0.2], [0.7, 0.25, 0.1], [0.9, -0.2, -0.35]])
def test_ik_reaches_the_target_in_mujoco(target):
    qs = R.solve_ik(ROBOT, target, [1.0, 0.0, 0.0], jax.random.key(0))
    m = mujoco.MjModel.from_xml_string(mjcf_xml(ROBOT))
    d = mujoco.MjData(m)
    for q in qs[:5]:
        assert np.all(q >= np.asarray(ROBOT.q_min)) and np.all(q <= np.asarray(ROBOT.q_max))
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        site = d.site("dh6")
        np.testing.assert_allclose(site.xpos, target, atol=1.5e-3)
        assert site.xmat.reshape(3, 3)[:, 2] @ np.array([1.0, 0, 0]) > 0.999


def test_unreachable_target_is_a_clear_error():
    with pytest.raises(ValueError, match="out of the UR10e's reach"):
        R.solve_ik(ROBOT, [2.5, 0, 0], [1.0, 0, 0], jax.random.key(0))
    with pytest.raises(ValueError, match="unit vector"):
        R.solve_ik(ROBOT, [0.5, 0, 0], [2.0, 0, 0], jax.random.key(0))


def test_unrolled_spd_solve_matches_numpy():
    from blindjax.robot.ik import _spd_solve

    rng = np.random.default_rng(0)
    for _ in range(20):
        m = rng.normal(size=(6, 6))
        a = m @ m.T + 1e-3 * np.eye(6)
        b = rng.normal(size=6)
        x = np.asarray(_spd_solve(jnp.asarray(a, jnp.float32), jnp.asarray(b, jnp.float32)))
        ref = np.linalg.solve(a, b)
        np.testing.assert_allclose(x, ref, rtol=0, atol=2e-4 * np.abs(ref).max())
