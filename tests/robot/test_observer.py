"""The momentum observer against MuJoCo's C engine: M and b against `mj_fullM` / `qfrc_bias`,
Ṁq̇ against central differences of `mj_fullM`, and the residual against Jᵀf (J from `mj_jac`)
on arms simulated by the C engine with a known force applied through `xfrc_applied`."""

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

import blindjax.robot as R
from blindjax.errors import ConfigError
from blindjax.robot import dynamics as D
from blindjax.robot import observer as O

ROBOT = R.ur10e()
NOMINAL = D.arm_dynamics(ROBOT)
# A model error of the size the MJX backend draws by default: masses ±2 %, inertias ±10 %,
# friction ±10 %, with alternating signs (the simulated arm vs the observer's model).
SIGNS = np.array([1, -1, 1, -1, 1, -1], float)
ERROR = dict(mass_scale=1 + 0.02 * SIGNS, inertia_scale=1 - 0.1 * SIGNS,
             friction_scale=1 + 0.1 * SIGNS)
NOISE = np.array([0.5, 0.5, 0.5, 0.13, 0.13, 0.13])
Q0 = np.array([0.3, -1.6, 1.7, -1.5, -1.5, 0.4])


def c_model(mass_scale=1.0, inertia_scale=1.0, friction_scale=1.0):
    """The simulated arm in the C engine (same scalings as `arm_dynamics`)."""
    mj = D.arm_mjmodel(ROBOT)
    mj.body_mass[2:8] *= np.broadcast_to(mass_scale, (6,))
    mj.body_inertia[2:8] *= np.broadcast_to(inertia_scale, (6,))[:, None]
    return mj, np.broadcast_to(friction_scale, (6,))


def c_friction(qd, scale):
    return (np.asarray(D.VISCOUS) * qd + np.asarray(D.COULOMB) * np.tanh(qd / D.COULOMB_VELOCITY)) * scale


def simulate(steps, q_ref, *, truth=(1.0, 1.0, 1.0), force=None, noise=None, seed=0):
    """Run the C engine under a computed-torque controller on the *nominal* model.

    q_ref(t) -> (q, qd, qdd) references; force: (body, point (3,) world, f (3,), t_on) applied
    with `xfrc_applied` at a point fixed on the body. Returns q, qd, tau (T, 6) (tau = the
    commanded torque plus noise: what the observer reads), J^T f (T, 6)."""
    mj, fscale = c_model(*truth)
    nom, _ = c_model()
    d, dn = mujoco.MjData(mj), mujoco.MjData(nom)
    rng = np.random.default_rng(seed)
    q0, _, _ = q_ref(0.0)
    d.qpos[:] = q0
    mujoco.mj_forward(mj, d)
    local = None
    if force is not None:
        body, point, f, t_on = force
        local = d.xmat[body].reshape(3, 3).T @ (np.asarray(point) - d.xpos[body])
    out = {k: np.zeros((steps, 6)) for k in ("q", "qd", "tau", "jtf")}
    kp, kd = 900.0, 60.0
    for k in range(steps):
        t = k * mj.opt.timestep
        qr, qdr, qddr = q_ref(t)
        dn.qpos[:], dn.qvel[:] = d.qpos, d.qvel
        mujoco.mj_forward(nom, dn)
        m_nom = np.zeros((6, 6))
        mujoco.mj_fullM(nom, dn, m_nom)
        acc = qddr + kp * (qr - d.qpos) + kd * (qdr - d.qvel)
        tau = m_nom @ acc + dn.qfrc_bias + c_friction(d.qvel, 1.0)
        d.qfrc_applied[:] = tau - c_friction(d.qvel, fscale)
        d.xfrc_applied[:] = 0.0
        jtf = np.zeros(6)
        if force is not None and t >= t_on:
            p = d.xpos[body] + d.xmat[body].reshape(3, 3) @ local
            d.xfrc_applied[body, :3] = f
            d.xfrc_applied[body, 3:] = np.cross(p - d.xipos[body], f)
            jac = np.zeros((3, 6))
            mujoco.mj_jac(mj, d, jac, None, p, body)
            jtf = jac.T @ f
        out["q"][k], out["qd"][k], out["jtf"][k] = d.qpos, d.qvel, jtf
        out["tau"][k] = tau + (0.0 if noise is None else noise * rng.standard_normal(6))
        mujoco.mj_step(mj, d)
    return out


DEFAULT = O.ObserverConfig()


def observe(run, config=DEFAULT, dyn=NOMINAL):
    res, state = jax.jit(O.run_observer, static_argnums=1)(
        dyn, config, *(jnp.asarray(run[k], jnp.float32) for k in ("q", "qd", "tau")))
    return np.asarray(res), state


def hold(t):
    return Q0, np.zeros(6), np.zeros(6)


def test_mass_matrix_and_bias_match_the_c_engine():
    mj, _ = c_model()
    d = mujoco.MjData(mj)
    rng = np.random.default_rng(1)
    terms = jax.jit(D.arm_terms)
    for _ in range(5):
        q, qd = rng.uniform(-3, 3, 6), rng.uniform(-1.5, 1.5, 6)
        d.qpos[:], d.qvel[:] = q, qd
        mujoco.mj_forward(mj, d)
        m_c = np.zeros((6, 6))
        mujoco.mj_fullM(mj, d, m_c)
        t = terms(NOMINAL, jnp.asarray(q, jnp.float32), jnp.asarray(qd, jnp.float32))
        np.testing.assert_allclose(np.asarray(t.mass), m_c, atol=2e-5 * np.abs(m_c).max())
        np.testing.assert_allclose(np.asarray(t.bias), d.qfrc_bias, atol=1e-4 * np.abs(d.qfrc_bias).max() + 1e-5)
        # beta = b - Mdot qd, Mdot from central differences of the C engine's M along qd
        h = 1e-6
        m_pm = []
        for s in (h, -h):
            d.qpos[:] = q + s * qd
            mujoco.mj_forward(mj, d)
            mm = np.zeros((6, 6))
            mujoco.mj_fullM(mj, d, mm)
            m_pm.append(mm)
        mdot = (m_pm[0] - m_pm[1]) / (2 * h)
        d.qpos[:] = q
        mujoco.mj_forward(mj, d)
        beta = d.qfrc_bias - mdot @ qd
        np.testing.assert_allclose(np.asarray(t.beta), beta, atol=1e-4 * np.abs(beta).max() + 1e-5)
    # the model error scales what it says
    heavy = D.arm_dynamics(ROBOT, mass_scale=2.0)
    g1 = np.asarray(D.bias_force(heavy, jnp.asarray(Q0, jnp.float32), jnp.zeros(6)))
    g0 = np.asarray(D.bias_force(NOMINAL, jnp.asarray(Q0, jnp.float32), jnp.zeros(6)))
    np.testing.assert_allclose(g1, 2 * g0, rtol=1e-4, atol=1e-4)


def test_residual_converges_to_jtf_of_a_force_on_a_held_arm():
    # 30 N into the forearm (body 4), switched on at 0.2 s; the arm holds Q0
    f = np.array([0.0, 18.0, -24.0])
    mj, _ = c_model()
    d = mujoco.MjData(mj)
    d.qpos[:] = Q0
    mujoco.mj_forward(mj, d)
    point = d.xpos[4] + d.xmat[4].reshape(3, 3) @ np.array([0.3, 0.0, 0.04])
    run = simulate(600, hold, force=(4, point, f, 0.2))
    res, state = observe(run)
    want = run["jtf"][-1]
    assert np.linalg.norm(want) > 10
    assert np.linalg.norm(res[-1] - want) <= 0.05 * np.linalg.norm(want)
    np.testing.assert_allclose(res[-1], want, atol=0.05 * np.abs(want).max())
    assert np.abs(res[:90]).max() < 0.05  # before the force: nothing
    assert bool(state.detected) and 100 <= int(state.detect_step) < 130  # lag ~ 1/K


def test_residual_tracks_jtf_on_a_moving_arm_with_a_wrist_force():
    # joints 1, 2, 4 move at up to 0.3 rad/s; 15 N on wrist 3 (body 7) from 0.1 s
    w = np.array([0.3, 0.2, 0.0, 0.3, 0.0, 0.0])

    def ref(t):
        return Q0 + w * t, w, np.zeros(6)

    mj, _ = c_model()
    d = mujoco.MjData(mj)
    d.qpos[:] = Q0
    mujoco.mj_forward(mj, d)
    point = d.xpos[7] + d.xmat[7].reshape(3, 3) @ np.array([0.0, 0.045, -0.02])
    run = simulate(500, ref, force=(7, point, np.array([-9.0, 12.0, 0.0]), 0.1))
    res, _ = observe(run)
    for k in (300, 400, 499):  # 0.4–0.9 s after the force came on: ≥ 20 time constants
        want = run["jtf"][k]
        assert np.linalg.norm(res[k] - want) <= 0.05 * np.linalg.norm(want), (k, res[k], want)


@pytest.mark.slow
def test_no_false_detection_over_a_minute_of_free_motion_with_noise_and_model_error():
    # sinusoids on every joint, peak speed 0.3 rad/s; default noise and model error
    amp = np.array([0.6, 0.4, 0.6, 0.6, 0.6, 0.6])
    omega = 0.3 / amp
    phase = np.arange(6)

    def ref(t):
        s = np.sin(omega * t + phase) - np.sin(phase)
        c = np.cos(omega * t + phase)
        return Q0 + amp * s, amp * omega * c, -amp * omega ** 2 * (s + np.sin(phase))

    steps = 32_000  # 64 s
    run = simulate(steps, ref, truth=tuple(ERROR.values()), noise=NOISE, seed=3)
    res, state = observe(run)
    peak = np.abs(res).max(0)
    print("free-motion peak |r| per joint (Nm):", np.round(peak, 2))
    assert not bool(state.detected), peak
    assert np.all(peak < 0.8 * np.asarray(O.ObserverConfig().threshold)), peak


def test_noise_alone_passes_the_lag_attenuated():
    # at rest, noise only: r's std per joint is σ √(K dt / (2 − K dt)) (a first-order filter)
    run = simulate(4000, hold, noise=NOISE, seed=5)
    res, state = observe(run)
    k = np.asarray(O.ObserverConfig().gain) * 0.002
    want = NOISE * np.sqrt(k / (2 - k))
    np.testing.assert_allclose(res[500:].std(0), want, rtol=0.15)
    assert not bool(state.detected)


def test_settings_and_inputs_are_checked():
    with pytest.raises(ConfigError, match="gain"):
        O.ObserverConfig(gain=(2000.0,) * 6)
    with pytest.raises(ConfigError, match="threshold"):
        O.ObserverConfig(threshold=(1.0, 1.0, -1.0, 1.0, 1.0, 1.0))
    with pytest.raises(ConfigError, match="mass_scale"):
        D.arm_dynamics(ROBOT, mass_scale=-1.0)
    z = np.zeros((10, 6))
    bad = z.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="tau has a non-finite value nan at index"):
        O.run_observer(NOMINAL, O.ObserverConfig(), z, z, bad)
    with pytest.raises(ValueError, match=r"qd must have shape \(\.\.\., 6\)"):
        O.run_observer(NOMINAL, O.ObserverConfig(), z, np.zeros((10, 5)), z)


def test_observer_step_vmaps_over_scenes():
    rng = np.random.default_rng(2)
    q = jnp.asarray(rng.uniform(-2, 2, (3, 6)), jnp.float32)
    qd = jnp.asarray(rng.uniform(-1, 1, (3, 6)), jnp.float32)
    tau = jnp.asarray(rng.uniform(-5, 5, (3, 6)), jnp.float32)
    cfg = O.ObserverConfig()
    init = jax.vmap(O.observer_init, in_axes=(None, 0, 0))(NOMINAL, q, qd)
    step = jax.jit(jax.vmap(O.observer_step, in_axes=(None, None, 0, 0, 0, 0)), static_argnums=1)
    batched = step(NOMINAL, cfg, init, q, qd, tau)
    single = jax.jit(lambda q, qd, tau: O.observer_step(NOMINAL, cfg, O.observer_init(NOMINAL, q, qd),
                                                        q, qd, tau))
    for i in range(3):
        one = single(q[i], qd[i], tau[i])
        np.testing.assert_allclose(np.asarray(batched.predicted[i]), np.asarray(one.predicted),
                                   rtol=1e-5, atol=1e-5)
