"""The learned link estimator: its synthetic contacts against kinematics and the observer's
closed-form response, the shipped checkpoint's held-out accuracy, and bad checkpoints."""

import dataclasses
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import blindjax.robot as R
from blindjax.contact import link_estimator as le
from blindjax.contact import synthetic as synth
from blindjax.contact.cpf import CPFConfig, CPFLocalizer
from blindjax.contracts import Execution, ExecutionTruth, JointSignals
from blindjax.errors import ConfigError
from blindjax.robot.observer import ObserverConfig
from blindjax.world import VoxelGrid

ROBOT = R.ur10e()
GRID = VoxelGrid.create((-1.5, -1.5, -1.0), (30, 30, 28), 0.1)
CLEAN = synth.SyntheticConfig(rise_s=(0.0, 0.0), model_error=0.0, sensor_std=(0.0,) * 6)


@pytest.fixture(scope="module")
def clean():
    return synth.synthetic_contacts(ROBOT, 64, 3, CLEAN)


def test_synthetic_contacts_sit_on_the_contacted_sample(clean):
    points, normals = R.surface_points(ROBOT, clean.q)
    i, s = np.arange(64), np.asarray(clean.sample)
    np.testing.assert_allclose(np.asarray(points)[i, s], np.asarray(clean.point), atol=1e-5)
    np.testing.assert_allclose(np.asarray(normals)[i, s], np.asarray(clean.normal), atol=1e-5)
    np.testing.assert_array_equal(np.asarray(ROBOT.surface_link)[s], np.asarray(clean.link))


def test_synthetic_forces_push_into_the_surface_inside_the_friction_cone(clean):
    f, n = np.asarray(clean.force), np.asarray(clean.normal)
    mag = np.linalg.norm(f, axis=-1)
    assert np.all((mag >= 10.0 - 1e-3) & (mag <= 60.0 + 1e-3))
    angle = np.arccos(np.clip(np.sum(-f * n, -1) / mag, -1, 1))
    assert np.all(angle <= np.arctan(CLEAN.mu) + 1e-4)


def test_synthetic_motion_drives_the_contact_point_into_the_obstacle(clean):
    for i in range(8):
        jac = np.asarray(R.point_jacobian(ROBOT, clean.q[i], clean.link[i],
                                          ROBOT.surface_local[clean.sample[i]]))[:3]
        assert float(np.dot(np.asarray(clean.normal[i]), jac @ np.asarray(clean.qd[i]))) > 0


def test_noise_free_residual_follows_the_observers_first_order_response(clean):
    # A held force from t = 0: r_j after k samples = τ_j (1 − (1 − K_j dt)^k), τ = Jᵀ f.
    obs = ObserverConfig()
    gain, dt = np.asarray(obs.gain), obs.dt
    for i in range(16):
        jac = np.asarray(R.point_jacobian(ROBOT, clean.q[i], clean.link[i],
                                          ROBOT.surface_local[clean.sample[i]]))[:3]
        tau = jac.T @ np.asarray(clean.force[i], np.float64)
        k = round(float(clean.since_onset[i]) / dt)
        want = tau * (1.0 - (1.0 - gain * dt) ** k)
        np.testing.assert_allclose(np.asarray(clean.residual[i, -1]), want, rtol=1e-3, atol=1e-4)
        assert np.any(np.abs(want) > np.asarray(obs.threshold))  # detected


def test_shipped_checkpoint_names_the_link_of_held_out_contacts():
    estimator = le.load()
    data = synth.synthetic_contacts(ROBOT, 600, 12345)  # seeds 0 and 1 trained and tested it
    acc = le.accuracy(estimator, data)
    majority = np.max(np.bincount(np.asarray(data.link))) / 600
    assert acc["accuracy"] >= 0.6 and acc["accuracy"] > majority + 0.3, acc
    weights = np.asarray(estimator.link_weights(data.residual[:5], data.q[:5], 0.1))
    assert weights.shape == (5, 7)
    np.testing.assert_array_equal(weights[:, 0], 0.0)
    assert np.all((weights[:, 1:] >= 0.1 - 1e-6) & (weights[:, 1:] <= 1.0 + 1e-6))


def tiny(tmp_path):
    config = le.LinkEstimatorConfig(window=4, hidden=(8,))
    data = synth.synthetic_contacts(ROBOT, 64, 0, synth.SyntheticConfig(window=4))
    model = le.train(data, config, steps=20, batch=32)
    return le.save(tmp_path / "ckpt", model, config, {"accuracy": 0.0}), model, config, data


def test_a_saved_checkpoint_loads_to_the_same_predictions(tmp_path):
    path, model, config, data = tiny(tmp_path)
    loaded = le.load(path)
    assert loaded.config == config
    np.testing.assert_allclose(np.asarray(loaded.probabilities(data.residual, data.q)),
                               np.asarray(le.LinkEstimator(model, config).probabilities(
                                   data.residual, data.q)), rtol=1e-6, atol=1e-7)


def test_missing_and_corrupt_checkpoints_name_the_file(tmp_path):
    with pytest.raises(ValueError, match=f"no link-estimator checkpoint at {tmp_path / 'nope'}"):
        le.load(tmp_path / "nope")
    with pytest.raises(ValueError, match="no link-estimator checkpoint at .*nope"):
        CPFLocalizer(GRID, ROBOT, CPFConfig(link_estimator_checkpoint=str(tmp_path / "nope")))
    path, *_ = tiny(tmp_path)
    bad = tmp_path / "bad_config"
    shutil.copytree(path, bad)
    (bad / "config.json").write_text("{not json")
    with pytest.raises(ValueError, match=f"{bad / 'config.json'} is unreadable"):
        le.load(bad)
    wrong = tmp_path / "wrong_shape"
    shutil.copytree(path, wrong)
    (wrong / "config.json").write_text('{"window": 8, "hidden": [8]}')
    with pytest.raises(ValueError, match=f"{wrong / 'state'} is unreadable or does not match"):
        le.load(wrong)


@pytest.mark.slow  # ~30 s on 2 CPU cores: compiles the vmapped localizer and the filter
def test_the_localizer_reweights_with_the_estimator_and_checks_the_window():
    data = synth.synthetic_contacts(ROBOT, 3, 99)
    b, w = 3, data.residual.shape[1]
    config = CPFConfig(admissible=False, unexplored=False)
    localizer = CPFLocalizer(GRID, ROBOT, config)

    def execution(window):
        z6 = jnp.zeros((b, 6))
        signals = JointSignals(t=jnp.zeros((b, window.shape[1])),
                               q=jnp.repeat(data.q[:, None], window.shape[1], 1),
                               qd=jnp.repeat(data.qd[:, None], window.shape[1], 1),
                               tau=jnp.zeros_like(window), residual=window)
        return Execution(
            reached=jnp.zeros(b, bool), contact=jnp.ones(b, bool), n_done=jnp.zeros(b, jnp.int32),
            failed_edge=jnp.zeros(b, jnp.int32), q_col=z6, q_end=z6, exec_s=jnp.zeros(b),
            path_length=jnp.zeros(b), free=jnp.zeros((b,) + GRID.shape, bool), signals=signals,
            truth=ExecutionTruth(contact_point=data.point, contact_link=data.link,
                                 first_link=data.link))

    keys = jax.random.split(jax.random.key(0), b)
    free = jnp.zeros((b,) + GRID.shape, bool)
    est = localizer(execution(data.residual), free, keys)
    assert np.all(np.asarray(est.valid))
    # The same filter, given the estimator's weights by hand, gives the same estimate.
    from blindjax.contact.cpf import particle_filter
    weights = localizer.link_estimator.link_weights(data.residual, data.q, 0.1)
    for i in range(b):
        one = particle_filter(ROBOT, data.q[i], data.residual[i], keys[i], config,
                              link_weights=weights[i])
        np.testing.assert_allclose(np.asarray(one.point), np.asarray(est.point[i]), atol=1e-6)
    with pytest.raises(ValueError, match=f"reads {w} residual samples; the backend's window has 5"):
        localizer(execution(data.residual[:, -5:]), free, keys)


@pytest.mark.parametrize("cls, field, value", [
    (le.LinkEstimatorConfig, "window", 0), (le.LinkEstimatorConfig, "hidden", ()),
    (le.LinkEstimatorConfig, "use_q", 1), (le.LinkEstimatorConfig, "std", (1.0,) * 5),
    (synth.SyntheticConfig, "force_n", (5.0, 1.0)), (synth.SyntheticConfig, "window", 0),
])
def test_configs_reject_bad_settings(cls, field, value):
    with pytest.raises(ConfigError, match=f"{field}="):
        dataclasses.replace(cls(), **{field: value})
