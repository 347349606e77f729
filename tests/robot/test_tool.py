"""The flange's payload: merged into the last link, M and b equal MuJoCo's for the same mass
held by a separate jointless child body at the flange (the C engine's own rigid-body merge);
bad tool declarations are refused naming the field."""

import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import blindjax.robot as R
from blindjax.errors import ConfigError
from blindjax.robot import dynamics as D
from blindjax.robot.mjcf import mjcf_xml
from blindjax.robot.tool import Tool

ROBOT = R.ur10e()
MASS, COG = 2.5, np.array([0.03, -0.02, 0.08])


def _with_child_body():
    """The arm's MJCF with the payload as its own body at the flange site's frame."""
    xml = mjcf_xml(ROBOT)
    site = next(line for line in xml.splitlines() if 'name="dh6"' in line).strip()
    pos = site.split('pos="')[1].split('"')[0]
    quat = site.split('quat="')[1].split('"')[0]
    child = (f'<body name="payload" pos="{pos}" quat="{quat}"><inertial pos="{" ".join(map(str, COG))}" '
             f'mass="{MASS}" diaginertia="1e-12 1e-12 1e-12"/></body>')
    xml = xml.replace(site, site + child)
    mj = mujoco.MjModel.from_xml_string(xml)
    mj.dof_damping[:] = 0.0
    return mj


def test_payload_matches_a_welded_child_body_in_the_c_engine():
    reference = _with_child_body()
    d = mujoco.MjData(reference)
    dyn = D.arm_dynamics(ROBOT, tool=Tool(payload_kg=MASS, cog=tuple(COG)))
    bare = D.arm_dynamics(ROBOT)
    rng = np.random.default_rng(3)
    for _ in range(4):
        q, qd = rng.uniform(-3, 3, 6), rng.uniform(-1, 1, 6)
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(reference, d)
        m_ref = np.zeros((6, 6))
        mujoco.mj_fullM(reference, d, m_ref)
        args = jnp.asarray(q, jnp.float32), jnp.asarray(qd, jnp.float32)
        terms, terms_bare = D.arm_terms(dyn, *args), D.arm_terms(bare, *args)
        np.testing.assert_allclose(np.asarray(terms.mass), m_ref, atol=3e-5 * np.abs(m_ref).max())
        np.testing.assert_allclose(np.asarray(terms.bias), d.qfrc_bias,
                                   atol=1e-4 * np.abs(d.qfrc_bias).max() + 1e-5)
        # the payload is not negligible: the bare model misses it by more than the tolerance
        assert np.max(np.abs(np.asarray(terms_bare.bias) - d.qfrc_bias)) > 1.0


def test_a_bare_flange_changes_nothing_and_bad_tools_are_refused():
    np.testing.assert_array_equal(np.asarray(D.arm_dynamics(ROBOT, tool=Tool()).mass),
                                  np.asarray(D.arm_dynamics(ROBOT).mass))
    assert Tool().bare and not Tool(tcp=(0, 0, 0.1, 0, 0, 0)).bare
    with pytest.raises(ConfigError, match="payload_kg"):
        Tool(payload_kg=-1.0)
    with pytest.raises(ConfigError, match="tcp"):
        Tool(tcp=(0.0, 0.0, 0.1))
    with pytest.raises(ConfigError, match="cog.*within 1.0 m"):
        Tool(payload_kg=1.0, cog=(0.0, 0.0, 3.0))
