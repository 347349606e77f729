"""UR10e kinematics against MuJoCo's C engine, pytorch-kinematics and a textbook DH product."""

import jax
import mujoco
import numpy as np
import pytest

import blindjax.robot as R
from blindjax.robot.mjcf import LINK_NAMES, mjcf_xml

ROBOT = R.ur10e()
RNG = np.random.default_rng(0)
QS = np.concatenate([np.zeros((1, 6)), RNG.uniform(-np.pi, np.pi, (15, 6))])


@pytest.fixture(scope="module")
def mj():
    m = mujoco.MjModel.from_xml_string(mjcf_xml(ROBOT))
    return m, mujoco.MjData(m)


def textbook_dh(q):
    """Standard DH, written independently: T_i = Rz(q) Tz(d) Tx(a) Rx(alpha)."""
    a = [0, -0.6127, -0.57155, 0, 0, 0]
    d = [0.1807, 0, 0, 0.17415, 0.11985, 0.11655]
    al = [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0]
    t = np.eye(4)
    for i in range(6):
        rz = np.eye(4)
        rz[:2, :2] = [[np.cos(q[i]), -np.sin(q[i])], [np.sin(q[i]), np.cos(q[i])]]
        tz = np.eye(4)
        tz[2, 3] = d[i]
        tx = np.eye(4)
        tx[0, 3] = a[i]
        rx = np.eye(4)
        rx[1:3, 1:3] = [[np.cos(al[i]), -np.sin(al[i])], [np.sin(al[i]), np.cos(al[i])]]
        t = t @ rz @ tz @ tx @ rx
    return t


def test_flange_at_zero_is_the_published_pose():
    f = np.asarray(R.flange_pose(ROBOT, np.zeros(6)))
    # x = a2 + a3, y = -(d4 + d6), z = d1 - d5 (UR10e zero pose, tool z along -y of base)
    np.testing.assert_allclose(f[:3, 3], [-1.18425, -0.2907, 0.06085], atol=1e-6)
    np.testing.assert_allclose(f[:3, 2], [0, -1, 0], atol=1e-6)


@pytest.mark.parametrize("q", QS[:6])
def test_flange_matches_textbook_dh(q):
    np.testing.assert_allclose(np.asarray(R.flange_pose(ROBOT, q)), textbook_dh(q), atol=1e-6)


def test_link_frames_match_mujoco(mj):
    m, d = mj
    frames = np.asarray(R.link_frames(ROBOT, QS))
    for q, f in zip(QS, frames):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for i in range(7):
            site = d.site(f"dh{i}")
            np.testing.assert_allclose(f[i, :3, 3], site.xpos, atol=1e-6)
            np.testing.assert_allclose(f[i, :3, :3], site.xmat.reshape(3, 3), atol=1e-6)


def test_point_jacobians_match_mj_jac(mj):
    m, d = mj
    for q in QS:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for link in range(1, 7):
            p_local = RNG.normal(0, 0.1, 3)
            f = np.asarray(R.link_frames(ROBOT, q))[link]
            p_world = f[:3, :3] @ p_local + f[:3, 3]
            jacp, jacr = np.zeros((3, 6)), np.zeros((3, 6))
            mujoco.mj_jac(m, d, jacp, jacr, p_world, m.body(LINK_NAMES[link]).id)
            jac = np.asarray(R.point_jacobian(ROBOT, q, link, p_local))
            np.testing.assert_allclose(jac[:3], jacp, atol=1e-6)
            np.testing.assert_allclose(jac[3:], jacr, atol=1e-6)


def test_jacobian_is_jacfwd_of_kinematics():
    p_local = np.array([0.05, -0.02, 0.1], np.float32)

    def pos(q, link):
        f = R.link_frames(ROBOT, q)[link]
        return f[:3, :3] @ p_local + f[:3, 3]

    for q in QS[:6].astype(np.float32):
        for link in (2, 4, 6):
            auto = np.asarray(jax.jacfwd(pos)(q, link))
            jac = np.asarray(R.point_jacobian(ROBOT, q, link, p_local))
            np.testing.assert_allclose(jac[:3], auto, atol=1e-5)


def test_batched_shapes_and_batch_equals_single():
    q = QS.reshape(4, 4, 6)
    frames = np.asarray(jax.jit(R.link_frames)(ROBOT, q))
    assert frames.shape == (4, 4, 7, 4, 4)
    np.testing.assert_allclose(frames[1, 2], np.asarray(R.link_frames(ROBOT, q[1, 2])), atol=1e-6)
    spheres = jax.vmap(R.link_spheres, in_axes=(None, 0))(ROBOT, q)
    assert spheres.shape == (4, 4, ROBOT.num_spheres, 4)
    jac = R.point_jacobian(ROBOT, q, np.full((4, 4), 6), np.zeros((4, 4, 3)))
    assert jac.shape == (4, 4, 6, 6)


def test_pytorch_kinematics_chain_from_the_same_mjcf_agrees():
    torch = pytest.importorskip("torch")
    pk = pytest.importorskip("pytorch_kinematics")
    import pytorch_kinematics.mjcf as pk_mjcf

    # pytorch-kinematics 0.10 keys its joint map by mujoco enums, which mujoco 3.17 no longer
    # compares equal to the numpy ints it reads back; re-key by int.
    pk_mjcf.JOINT_TYPE_MAP = {int(k): v for k, v in pk_mjcf.JOINT_TYPE_MAP.items()}
    chain = pk.build_chain_from_mjcf(mjcf_xml(ROBOT)).to(dtype=torch.float64)
    fk = chain.forward_kinematics(torch.tensor(QS))
    frames = np.asarray(R.link_frames(ROBOT, QS))
    for i in range(7):
        np.testing.assert_allclose(fk[f"dh{i}"].get_matrix().numpy(), frames[:, i], atol=1e-6)
    serial = pk.SerialChain(chain, "dh6", dtype=torch.float64)
    loc = torch.tensor([[0.0, 0.03, 0.05]], dtype=torch.float64)
    pk_jac = serial.jacobian(torch.tensor(QS), locations=loc.expand(len(QS), 3)).numpy()
    ours = np.asarray(R.point_jacobian(ROBOT, QS, np.full(len(QS), 6), np.tile(loc.numpy(), (len(QS), 1))))
    np.testing.assert_allclose(ours, pk_jac, atol=1e-6)


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros(5), r"shape \(\.\.\., 6\)"),
        (np.array([0, 0, 4.0, 0, 0, 0]), r"joint 3"),
        (np.array([0, np.nan, 0, 0, 0, 0]), r"non-finite"),
    ],
)
def test_check_q_names_the_bad_value(bad, match):
    with pytest.raises(ValueError, match=match):
        R.check_q(ROBOT, bad)
