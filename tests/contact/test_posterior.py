"""The exhaustive contact posterior (`contact=posterior`): its scores against scipy's NNLS, its
decision against a brute-force count, its soft refinements, its fitted noise model, and its
accuracy on realistic synthetic contacts (noisy, biased, friction-tilted, on every link)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import nnls

import blindjax.robot as R
from blindjax.contact import synthetic as synth
from blindjax.contact.nnls import cone_rays
from blindjax.contact.posterior import (
    FITTED_RESIDUAL_STD,
    PosteriorConfig,
    PosteriorLocalizer,
    decide,
    log_posterior,
)
from blindjax.contracts import Execution, ExecutionTruth, JointSignals
from blindjax.errors import ConfigError
from blindjax.stages import LOCALIZERS
from blindjax.world import VoxelGrid

ROBOT = R.ur10e()
GRID = VoxelGrid.create((-1.5, -1.5, -1.0), (60, 60, 56), 0.05)
PLAIN = PosteriorConfig(admissible=False, unexplored=False, link_estimator=False)
UNIFORM = jnp.ones(7, jnp.float32)


@pytest.fixture(scope="module")
def realistic():
    """Synthetic contacts as the observer reports them: forces of 10-60 N anywhere in the
    friction cone, sensor noise, model-error bias, windows ending during the rise or settled,
    on links 1..6 (uniform), at uniform configurations (a fixed seed apart from training's)."""
    return synth.synthetic_contacts(ROBOT, 48, 2_000_003)


def test_every_sample_is_scored_as_scipy_nnls_scores_it(realistic):
    i = 0
    q, r = realistic.q[i], realistic.residual[i, -1]
    log_w, points, normals = jax.jit(
        lambda q, qd, r: log_posterior(ROBOT, q, qd, r, None, None, UNIFORM, PLAIN))(
        q, realistic.qd[i], r)
    std = np.asarray(PLAIN.residual_std)
    for p in np.random.default_rng(0).choice(len(points), 12, replace=False):
        jac = np.asarray(R.point_jacobian(ROBOT, q, ROBOT.surface_link[p],
                                          ROBOT.surface_local[p]))[:3]
        rays = np.asarray(cone_rays(normals[p][None], PLAIN.mu, PLAIN.n_rays))[0]
        a = (jac.T @ rays.T) / std[:, None]
        _, rnorm = nnls(a.astype(np.float64), (np.asarray(r) / std).astype(np.float64))
        assert float(log_w[p]) == pytest.approx(-0.5 * rnorm ** 2, rel=2e-3, abs=2e-3), p


def test_the_decision_holds_the_most_mass_within_the_radius():
    rng = np.random.default_rng(1)
    points = rng.uniform(-0.3, 0.3, (400, 3)).astype(np.float32)
    log_w = rng.normal(0.0, 3.0, 400).astype(np.float32)
    for radius in (0.0, 0.04, 0.1):
        got = int(decide(jnp.asarray(log_w), jnp.asarray(points), radius, 400))
        w = np.exp(log_w - log_w.max())
        d = np.linalg.norm(points[:, None] - points[None], axis=-1)
        mass = (w[None, :] * (d <= radius)).sum(1)
        assert mass[got] == pytest.approx(mass.max(), rel=1e-5), radius
    assert int(decide(jnp.asarray(log_w), jnp.asarray(points), 0.0, 400)) == int(np.argmax(log_w))


def test_the_refinements_are_soft_weights_that_compose(realistic):
    i = 1
    q, qd, r = realistic.q[i], realistic.qd[i], realistic.residual[i, -1]
    points = np.asarray(R.surface_points(ROBOT, q)[0])
    idx = np.floor((points - np.asarray(GRID.origin)) / GRID.voxel_size).astype(int)
    known = np.zeros(GRID.shape, bool)
    known[tuple(idx[::3].T)] = True  # every third sample's voxel is known free
    base = jax.jit(lambda: log_posterior(ROBOT, q, qd, r, known, GRID, UNIFORM, PLAIN)[0])()
    both = PosteriorConfig(link_estimator=False)
    soft = jax.jit(lambda: log_posterior(ROBOT, q, qd, r, known, GRID, UNIFORM, both)[0])()
    normals = np.asarray(R.surface_points(ROBOT, q)[1])
    probe = points + both.unexplored_probe_m * normals  # unexplored reads the obstacle's side
    pidx = np.floor((probe - np.asarray(GRID.origin)) / GRID.voxel_size).astype(int)
    inside = np.all((pidx >= 0) & (pidx < np.array(GRID.shape)), axis=-1)
    in_free = np.zeros(len(points), bool)
    in_free[inside] = known[tuple(pidx[inside].T)]
    assert in_free.any() and not in_free.all()
    speed_in = np.einsum("pc,pc->p", np.asarray(R.surface_points(ROBOT, q)[1]),
                         np.einsum("pij,j->pi", np.asarray(jax.vmap(
                             R.point_jacobian, in_axes=(None, None, 0, 0))(
                             ROBOT, q, ROBOT.surface_link, ROBOT.surface_local))[:, :3],
                             np.asarray(qd)))
    moving_in = speed_in > 0
    want = (np.asarray(base) + np.where(moving_in, 0.0, np.log(both.admissible_weight))
            + np.where(in_free, np.log(both.unexplored_weight), 0.0))
    # samples that barely move (|<n, v>| < 1 µm/s, e.g. on the base link's axis) may fall
    # either side of 0 in float32: compared apart from the others
    clear = np.abs(speed_in) > 1e-6
    assert clear.sum() > 0.9 * len(clear) and (~moving_in[clear]).any() and moving_in[clear].any()
    np.testing.assert_allclose(np.asarray(soft)[clear], want[clear], rtol=1e-5, atol=1e-4)
    rest = (np.asarray(soft) - np.asarray(base))[~clear] - np.where(
        in_free[~clear], np.log(both.unexplored_weight), 0.0)
    assert np.all(np.isclose(rest, 0.0, atol=1e-3)
                  | np.isclose(rest, np.log(both.admissible_weight), atol=1e-3)), rest
    hard = PosteriorConfig(link_estimator=False, unexplored_weight=0.0)
    excluded = jax.jit(lambda: log_posterior(ROBOT, q, qd, r, known, GRID, UNIFORM, hard)[0])()
    assert np.all(np.isneginf(np.asarray(excluded)[in_free]))


def test_the_noise_model_is_the_fitted_free_motion_residual():
    refit = synth.residual_std(synth.free_motion_windows(4000, 1))
    np.testing.assert_allclose(refit, FITTED_RESIDUAL_STD, rtol=0.06)
    assert PosteriorConfig().residual_std == FITTED_RESIDUAL_STD


@pytest.mark.slow
def test_realistic_contacts_on_every_link_beat_a_stated_floor(realistic):
    """Noisy, biased, friction-tilted contacts, links 1..6 alike, no known free space: the
    posterior (admissible on) finds at least 70 % within 4 cm overall, and at least 30 % of the
    forearm's (link 3: three joint torques for a point and a force; the filter without
    refinements found 19 % of them on the uniform benchmark). Measured 2026-12-18 (2-core CPU):
    34 of 48 (71 %), forearm 4 of 11."""
    localizer = PosteriorLocalizer(GRID, ROBOT, PosteriorConfig(unexplored=False,
                                                                link_estimator=False))
    ex = _executions(realistic)
    est = localizer(ex, jnp.zeros((ex.contact.shape[0],) + GRID.shape, bool), None)
    err = np.linalg.norm(np.asarray(est.point) - np.asarray(realistic.point), axis=-1)
    print(f"posterior within 4 cm: {np.mean(err < 0.04):.3f} of {len(err)}")
    assert np.mean(err < 0.04) >= 0.70, np.round(err, 3)
    forearm = np.asarray(realistic.link) == 3
    assert forearm.sum() >= 4 and np.mean(err[forearm] < 0.04) >= 0.3, np.round(err[forearm], 3)


def _executions(data):
    b, w = data.residual.shape[:2]
    signals = JointSignals(t=jnp.zeros((b, w)), q=jnp.repeat(data.q[:, None], w, 1),
                           qd=jnp.repeat(data.qd[:, None], w, 1),
                           tau=jnp.zeros_like(data.residual), residual=data.residual)
    return Execution(reached=jnp.zeros(b, bool), contact=jnp.ones(b, bool),
                     n_done=jnp.zeros(b, jnp.int32), failed_edge=jnp.zeros(b, jnp.int32),
                     q_col=data.q, q_end=data.q - 0.05 * data.qd, exec_s=jnp.zeros(b),
                     path_length=jnp.zeros(b), free=jnp.zeros((b,) + GRID.shape, bool),
                     signals=signals,
                     truth=ExecutionTruth(contact_point=data.point, contact_link=data.link,
                                          first_link=data.link))


def test_registered_and_its_settings_are_checked():
    assert LOCALIZERS.get("posterior").config is PosteriorConfig
    with pytest.raises(ConfigError, match="radius_m"):
        PosteriorConfig(radius_m=-1.0)
    with pytest.raises(ConfigError, match="unexplored_weight"):
        PosteriorConfig(unexplored_weight=2.0)
    with pytest.raises(ConfigError, match="residual_std"):
        PosteriorConfig(residual_std=(1.0, 2.0))


def test_the_localizer_needs_joint_signals(realistic):
    ex = _executions(jax.tree.map(lambda x: x[:2], realistic))
    z = jnp.zeros((2, 0, 6))
    empty = ex.replace(signals=JointSignals(t=jnp.zeros((2, 0)), q=z, qd=z, tau=z, residual=z))
    with pytest.raises(ValueError, match="contact=posterior needs a backend with joint signals"):
        PosteriorLocalizer(GRID, ROBOT, PLAIN)(empty, jnp.zeros((2,) + GRID.shape, bool), None)

