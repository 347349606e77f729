"""The contact particle filter on synthetic residuals τ = Jᵀf of a normal force."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import blindjax.robot as R
from blindjax.contact.cpf import (
    NO_SIGNALS,
    CPFConfig,
    CPFLocalizer,
    friction_cone_cost,
    heaviest_cluster,
    link_lower_bound,
    motion_direction,
    particle_filter,
)
from blindjax.contracts import Execution, ExecutionTruth, JointSignals
from blindjax.errors import ConfigError
from blindjax.stages import BACKENDS, LOCALIZERS
from blindjax.world import VoxelGrid

ROBOT = R.ur10e()
LINK = np.asarray(ROBOT.surface_link)
PLAIN = CPFConfig(admissible=False, unexplored=False, link_estimator=False)
REFINED = CPFConfig()  # both candidate refinements on, as in the paper (particle_filter takes
# the link estimator's output as link_weights; tests/contact/test_link_estimator.py)
GRID = VoxelGrid.create((-1.5, -1.5, -1.0), (60, 60, 56), 0.05)


def contacts(seed, links, n):
    """n random configurations and a 20-50 N force into the surface at a random sample of
    `links`: q (n, 6), residual τ = Jᵀf (n, 6), the sample index (n,), its point (n, 3)."""
    rng = np.random.default_rng(seed)
    q = rng.uniform(np.asarray(ROBOT.q_min), np.asarray(ROBOT.q_max), (n, 6)).astype(np.float32)
    sample = rng.choice(np.nonzero(np.isin(LINK, links))[0], n)
    points, normals = (np.asarray(x) for x in R.surface_points(ROBOT, q))
    jac = np.asarray(jax.vmap(R.point_jacobian, in_axes=(None, 0, 0, 0))(
        ROBOT, q, LINK[sample], ROBOT.surface_local[sample]))[:, :3]
    force = -rng.uniform(20, 50, (n, 1)) * normals[np.arange(n), sample]
    residual = np.einsum("nij,ni->nj", jac, force).astype(np.float32)
    return q, residual, sample, points[np.arange(n), sample]


def sample_at(q, point):
    """Index of the surface sample at `point` (the estimate is always one)."""
    points = np.asarray(R.surface_points(ROBOT, q)[0])
    return int(np.argmin(np.linalg.norm(points - point, axis=-1)))


@functools.lru_cache(maxsize=None)
def batched_filter(config, with_qd, with_known_free):
    def one(q, r, k, qd, kf):
        return particle_filter(ROBOT, q, r, k, config, qd=qd, known_free=kf,
                               grid=GRID if with_known_free else None)

    axes = (0, 0, 0, 0 if with_qd else None, 0 if with_known_free else None)
    return jax.jit(jax.vmap(one, in_axes=axes))


def filter_batch(config, q, residual, keys, qd=None, known_free=None):
    f = batched_filter(config, qd is not None, known_free is not None)
    return f(q, residual, keys, qd, known_free)


def exhaustive_costs(q, residual, config):
    """(B, P) ℓ of every surface sample."""
    sample = jnp.arange(LINK.shape[0])

    def one(q, r):
        return friction_cone_cost(ROBOT, q, sample, R.surface_points(ROBOT, q)[1], r, config)

    return np.asarray(jax.jit(jax.vmap(one))(q, residual))


@pytest.fixture(scope="module")
def wrist():
    q, residual, sample, point = contacts(0, [4, 5, 6], 40)
    keys = jax.random.split(jax.random.key(1), 40)
    return q, residual, keys, sample, point, filter_batch(PLAIN, q, residual, keys)


def test_finds_normal_contacts_on_the_wrist_within_2cm(wrist):
    _, _, _, _, point, est = wrist
    err = np.linalg.norm(np.asarray(est.point) - point, axis=-1)
    assert np.all(np.asarray(est.valid))
    assert np.mean(err < 0.02) >= 0.9, np.round(err, 3)
    np.testing.assert_array_equal(np.asarray(est.first_link), np.asarray(est.link))
    assert np.asarray(est.link).dtype == np.int32


def test_vmap_gives_the_per_item_answer(wrist):
    q, residual, keys, _, _, est = wrist
    for i in range(3):
        one = particle_filter(ROBOT, q[i], residual[i], keys[i], PLAIN)
        for field in ("point", "link", "normal", "first_link", "valid"):
            np.testing.assert_array_equal(np.asarray(getattr(one, field)),
                                          np.asarray(getattr(est, field)[i]))


def test_the_papers_cluster_estimate_finds_most_wrist_contacts(wrist):
    # Measured on 3 x 100 such contacts: 84-87 % within 2 cm (the elite default: 94-97 %).
    q, residual, keys, _, point, _ = wrist
    config = CPFConfig(admissible=False, unexplored=False, link_estimator=False,
                       estimate="cluster")
    est = filter_batch(config, q, residual, keys)
    err = np.linalg.norm(np.asarray(est.point) - point, axis=-1)
    assert np.all(np.asarray(est.valid))
    assert np.mean(err < 0.02) >= 0.75, np.round(err, 3)


def test_heaviest_cluster_matches_a_brute_force_count():
    rng = np.random.default_rng(11)
    points = rng.uniform(0.0, 0.2, (60, 3)).astype(np.float32)
    link = rng.integers(4, 7, 60).astype(np.int32)
    allowed = rng.uniform(size=60) < 0.8
    for trial in range(5):
        sample = rng.integers(0, 60, 30)
        log_w = rng.normal(0.0, 1.0, 30).astype(np.float32)
        got = int(heaviest_cluster(jnp.asarray(points), jnp.asarray(link), jnp.asarray(allowed),
                                   jnp.asarray(sample), jnp.asarray(log_w), 0.05))
        x, w = points[sample], np.exp(log_w - log_w.max())
        mass = [sum(w[j] for j in range(30) if link[sample[j]] == link[sample[i]]
                    and np.linalg.norm(x[j] - x[i]) <= 0.05) for i in range(30)]
        top = int(np.argmax(mass))
        members = [j for j in range(30) if link[sample[j]] == link[sample[top]]
                   and np.linalg.norm(x[j] - x[top]) <= 0.05]
        centroid = np.sum(w[members, None] * x[members], 0) / np.sum(w[members])
        ok = allowed & (link == link[sample[top]])
        want = np.flatnonzero(ok)[np.argmin(np.linalg.norm(points[ok] - centroid, axis=-1))]
        assert got == want, trial


def test_the_estimate_sits_on_the_surface_with_its_outward_normal(wrist):
    q, _, _, _, _, est = wrist
    for i in range(4):
        j = sample_at(q[i], np.asarray(est.point[i]))
        points, normals = R.surface_points(ROBOT, q[i])
        np.testing.assert_allclose(np.asarray(points[j]), np.asarray(est.point[i]), atol=1e-6)
        np.testing.assert_allclose(np.asarray(normals[j]), np.asarray(est.normal[i]), atol=1e-6)
        assert LINK[j] == int(est.link[i])


@pytest.mark.slow  # ~16 s on 2 CPU cores
def test_upper_arm_estimates_explain_the_residual_as_well_as_exhaustive_search():
    # One residual cannot pin a contact on links 1-3 (FACTS: 2-3 joints see it), so the
    # measure is the fit, not the distance: ℓ at the estimate against the least ℓ over every
    # surface sample. Δℓ = −2 log(likelihood ratio) ≤ 1: the estimate's likelihood is within
    # e^{-1/2} of the best sample's, less than one standard deviation (χ²₁) apart under Σ.
    q, residual, _, point = contacts(3, [1, 2, 3], 20)
    est = filter_batch(PLAIN, q, residual, jax.random.split(jax.random.key(2), 20))
    costs = exhaustive_costs(q, residual, PLAIN)
    chosen = np.array([costs[i, sample_at(q[i], np.asarray(est.point[i]))] for i in range(20)])
    assert np.all(np.asarray(est.valid))
    assert np.all(chosen - costs.min(axis=-1) <= 1.0), np.round(chosen - costs.min(-1), 3)


def test_the_first_generation_bound_never_exceeds_a_samples_cost():
    rng = np.random.default_rng(9)
    q = rng.uniform(-2.0, 2.0, (4, 6)).astype(np.float32)
    residual = rng.normal(0.0, 5.0, (4, 6)).astype(np.float32)
    costs = exhaustive_costs(q, residual, PLAIN)
    std = jnp.asarray(PLAIN.residual_std)
    bound = np.stack([np.asarray(link_lower_bound(jnp.asarray(r), std))[LINK] for r in residual])
    assert np.all(costs >= bound - 1e-3 * (1 + bound))
    assert np.any(np.isclose(costs, bound, rtol=1e-4))  # tight where the force fits exactly


@pytest.fixture(scope="module")
def refined():
    """Both refinements on, with the truth made inadmissible (q̇ turned so the true point moves
    away) and known free (a 10 cm ball about it, plus 30 % of all voxels)."""
    n = 8
    q, residual, sample, point = contacts(5, [3, 4, 5, 6], n)
    rng = np.random.default_rng(6)
    qd = rng.normal(0.0, 0.5, (n, 6)).astype(np.float32)
    vel = np.asarray(jax.vmap(R.surface_points, in_axes=(None, 0))(ROBOT, q)[1])
    true_normal = vel[np.arange(n), sample]
    true_vel = np.stack([np.asarray(R.point_jacobian(ROBOT, q[i], LINK[sample[i]],
                                                     ROBOT.surface_local[sample[i]]))[:3] @ qd[i]
                         for i in range(n)])
    qd *= -np.sign(np.sum(true_normal * true_vel, axis=-1, keepdims=True))
    centres = np.asarray(GRID.centers())
    ball = np.linalg.norm(centres[None] - point[:, None, None, None], axis=-1) < 0.10
    known_free = ball | (rng.uniform(size=(n,) + GRID.shape) < 0.3)
    keys = jax.random.split(jax.random.key(3), n)
    est = filter_batch(REFINED, q, residual, keys, qd, known_free)
    return q, residual, keys, qd, known_free, point, est


def test_unexplored_never_returns_a_point_in_a_known_free_voxel(refined):
    _, _, _, _, known_free, point, est = refined
    assert np.all(np.asarray(est.valid))
    probe = np.asarray(est.point) + REFINED.unexplored_probe_m * np.asarray(est.normal)
    flat = np.asarray(GRID.flat_index(GRID.world_to_index(probe)))
    inside = flat < GRID.size
    assert not np.any(known_free.reshape(len(flat), -1)[inside, flat[inside]])
    assert np.all(np.linalg.norm(np.asarray(est.point) - point, axis=-1) > 0.05)


FINE = VoxelGrid.create((-1.5, -1.5, -0.5), (150, 150, 110), 0.02)  # the scenes' voxel size


@pytest.fixture(scope="module")
def certified_surface():
    """Wrist contacts whose own voxel the motion certified free a moment before, as in the
    loop: known free is the robot's side of the true surface (the half-space behind its
    normal, 15 cm about it) and the true sample's voxel; the obstacle's side is unknown."""
    n = 8
    q, residual, sample, point = contacts(11, [4, 5, 6], n)
    normal = np.asarray(jax.vmap(R.surface_points, in_axes=(None, 0))(ROBOT, q)[1])[
        np.arange(n), sample]
    c = np.asarray(FINE.centers())
    d = c[None] - point[:, None, None, None]
    known_free = (np.einsum("bxyzk,bk->bxyz", d, normal) < 0) & (np.linalg.norm(d, axis=-1) < 0.15)
    own = np.asarray(FINE.world_to_index(point))
    known_free[np.arange(n), own[:, 0], own[:, 1], own[:, 2]] = True
    return q, residual, point, known_free


@pytest.mark.parametrize("probe_m, within_2cm", [(0.0, 0), (CPFConfig().unexplored_probe_m, 7)])
def test_unexplored_reads_the_obstacle_side_of_the_surface(certified_surface, probe_m, within_2cm):
    """The literal-voxel rule removes every true contact here; probing outward keeps them."""
    q, residual, point, known_free = certified_surface
    config = CPFConfig(admissible=False, link_estimator=False, unexplored_probe_m=probe_m)
    f = jax.jit(jax.vmap(lambda q, r, k, kf: particle_filter(ROBOT, q, r, k, config,
                                                             known_free=kf, grid=FINE)))
    est = f(q, residual, jax.random.split(jax.random.key(4), len(q)), known_free)
    err = np.linalg.norm(np.asarray(est.point) - point, axis=-1)
    if within_2cm:
        assert np.sum(err < 0.02) >= within_2cm
    else:
        assert np.all(err > 0.0)  # never the true sample


def test_admissible_never_returns_a_point_whose_surface_moves_away(refined):
    q, _, _, qd, _, _, est = refined
    for i in range(len(q)):
        j = sample_at(q[i], np.asarray(est.point[i]))
        jac = np.asarray(R.point_jacobian(ROBOT, q[i], LINK[j], ROBOT.surface_local[j]))[:3]
        assert float(np.dot(np.asarray(est.normal[i]), jac @ qd[i])) > 0.0


def test_no_admissible_candidate_gives_an_invalid_estimate(refined):
    q, residual, keys, qd, known_free, _, _ = refined
    at_rest = filter_batch(REFINED, q, residual, keys, np.zeros_like(qd), known_free)
    assert not np.any(np.asarray(at_rest.valid))
    all_free = filter_batch(REFINED, q, residual, keys, qd, np.ones_like(known_free))
    assert not np.any(np.asarray(all_free.valid))


@pytest.mark.slow  # ~12 s: three window shapes compile
def test_a_residual_window_uses_the_mean_of_its_last_rows(wrist):
    q, residual, keys, _, _, _ = wrist
    one = particle_filter(ROBOT, q[0], residual[0], keys[0], PLAIN)
    garbage = np.full((3, 6), 40.0, np.float32)
    window = np.concatenate([garbage, residual[:1]])
    last = particle_filter(ROBOT, q[0], window, keys[0], PLAIN)
    np.testing.assert_array_equal(np.asarray(last.point), np.asarray(one.point))
    d = np.float32(0.5)
    window = np.concatenate([garbage, residual[:1] + d, residual[:1] - d])
    mean2 = particle_filter(ROBOT, q[0], window, keys[0],
                            CPFConfig(admissible=False, unexplored=False, link_estimator=False,
                                      residual_samples=2))
    np.testing.assert_allclose(np.asarray(mean2.point), np.asarray(one.point), atol=1e-6)


def test_link_weights_exclude_links(wrist):
    q, residual, keys, _, _, _ = wrist
    only_6 = np.array([0, 0, 0, 0, 0, 0, 1], np.float32)
    est = particle_filter(ROBOT, q[0], residual[0], keys[0], PLAIN, link_weights=only_6)
    assert int(est.link) == 6 and bool(est.valid)


@pytest.mark.parametrize("bad, match", [
    (np.array([1.0, np.nan, 0, 0, 0, 0]), "residual has a non-finite value nan"),
    (np.array([1.0, 0, 0, np.inf, 0, 0]), "residual has a non-finite value inf"),
    (np.ones(5), r"residual must have shape \(6,\) or \(T, 6\)"),
    (np.ones((0, 6)), r"with T >= 1, got \(0, 6\)"),
    (np.ones((2, 3, 6)), r"got \(2, 3, 6\)"),
])
def test_bad_residuals_are_named(bad, match):
    with pytest.raises(ValueError, match=match):
        particle_filter(ROBOT, np.zeros(6), bad, jax.random.key(0), PLAIN)


def test_bad_inputs_are_named():
    key, r = jax.random.key(0), np.ones(6)
    with pytest.raises(ValueError, match="outside joint 3's limits"):
        particle_filter(ROBOT, [0, 0, 4.0, 0, 0, 0], r, key, PLAIN)
    with pytest.raises(ValueError, match="admissible=True needs qd"):
        particle_filter(ROBOT, np.zeros(6), r, key, CPFConfig(unexplored=False))
    with pytest.raises(ValueError, match="qd has a non-finite value nan"):
        particle_filter(ROBOT, np.zeros(6), r, key, CPFConfig(unexplored=False),
                        qd=[np.nan, 0, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="unexplored=True needs known_free"):
        particle_filter(ROBOT, np.zeros(6), r, key, CPFConfig(admissible=False))
    with pytest.raises(ValueError, match="known_free has shape"):
        particle_filter(ROBOT, np.zeros(6), r, key, CPFConfig(admissible=False),
                        known_free=np.zeros((4, 4, 4), bool), grid=GRID)
    with pytest.raises(ValueError, match="link_weights must be >= 0"):
        particle_filter(ROBOT, np.zeros(6), r, key, PLAIN, link_weights=[1, 1, 1, -1, 1, 1, 1])
    with pytest.raises(ValueError, match=r"link_weights must have shape \(7,\)"):
        particle_filter(ROBOT, np.zeros(6), r, key, PLAIN, link_weights=np.ones(6))


@pytest.mark.parametrize("field, value", [
    ("n_particles", 0), ("n_particles", 2.5), ("mu", -0.1), ("n_rays", 2), ("n_rays", 9),
    ("iterations", 0), ("motion_noise_m", 0.0), ("motion_noise_final_m", float("nan")),
    ("tempering_start", 0.0), ("tempering_start", 1.5), ("residual_std", (0.5,) * 5),
    ("residual_std", (0.5, 0.5, 0.5, 0.13, 0.13, -1.0)), ("residual_samples", 0),
    ("cluster_radius_m", -1.0), ("estimate", "mean"), ("admissible", 1),
    ("link_estimator", "yes"), ("link_estimator_checkpoint", None),
    ("link_estimator_floor", 0.0), ("link_estimator_floor", 1.5),
])
def test_config_rejects_out_of_range_settings(field, value):
    with pytest.raises(ConfigError, match=f"{field}="):
        CPFConfig(**{field: value})


def execution(signals, contact):
    b = contact.shape[0]
    z6 = jnp.zeros((b, 6))
    return Execution(
        reached=~contact, contact=contact, n_done=jnp.zeros(b, jnp.int32),
        failed_edge=jnp.zeros(b, jnp.int32), q_col=z6, q_end=z6, exec_s=jnp.zeros(b),
        path_length=jnp.zeros(b), free=jnp.zeros((b,) + GRID.shape, bool), signals=signals,
        truth=ExecutionTruth(contact_point=jnp.zeros((b, 3)),
                             contact_link=jnp.zeros(b, jnp.int32),
                             first_link=jnp.zeros(b, jnp.int32)))


def test_localizer_needs_joint_signals():
    empty = jax.tree.map(lambda x: jnp.broadcast_to(x, (2,) + x.shape), JointSignals.empty())
    localizer = CPFLocalizer(GRID, ROBOT, PLAIN)
    with pytest.raises(ValueError, match="needs a backend with joint signals"):
        localizer(execution(empty, jnp.array([True, True])), jnp.zeros((2,) + GRID.shape, bool),
                  jax.random.split(jax.random.key(0), 2))
    assert "backend=mjx" in NO_SIGNALS


def test_localizer_reads_the_window_and_masks_executions_without_contact(wrist):
    q, residual, keys, _, point, est = wrist
    w = 3
    signals = JointSignals(
        t=jnp.zeros((2, w)), q=jnp.repeat(jnp.asarray(q[:2])[:, None], w, axis=1),
        qd=jnp.ones((2, w, 6)), tau=jnp.zeros((2, w, 6)),
        residual=jnp.repeat(jnp.asarray(residual[:2])[:, None], w, axis=1))
    localizer = CPFLocalizer(GRID, ROBOT, PLAIN)
    out = localizer(execution(signals, jnp.array([True, False])),
                    jnp.zeros((2,) + GRID.shape, bool), keys[:2])
    assert out.point.shape == (2, 3) and out.link.shape == (2,)
    np.testing.assert_allclose(np.asarray(out.point[0]), np.asarray(est.point[0]), atol=1e-6)
    np.testing.assert_array_equal(np.asarray(out.valid), [True, False])


def test_motion_direction_is_the_way_from_the_edge_start_else_the_last_velocity():
    w = 3
    qd = jnp.stack([jnp.full((w, 6), 7.0), jnp.full((w, 6), -2.0)])
    signals = JointSignals(t=jnp.zeros((2, w)), q=jnp.zeros((2, w, 6)), qd=qd,
                           tau=jnp.zeros((2, w, 6)), residual=jnp.zeros((2, w, 6)))
    ex = execution(signals, jnp.array([True, True]))
    q_col = jnp.array([[0.3, 0.1, 0, 0, 0, 0], [0.2, 0, 0, 0, 0, 0]])
    q_end = jnp.array([[0.1, 0.1, 0, 0, 0, 0], [0.2, 0, 0, 0, 0, 0]])  # the second never left
    got = np.asarray(motion_direction(ex.replace(q_col=q_col, q_end=q_end)))
    np.testing.assert_allclose(got[0], [0.2, 0, 0, 0, 0, 0], atol=1e-7)
    np.testing.assert_array_equal(got[1], np.full(6, -2.0))


def test_contact_cpf_on_the_geometric_backend_stops_with_the_no_signals_error():
    from blindjax.sim.geometric import GeometricWorld
    from blindjax.world import distance_field

    grid = VoxelGrid.create((-1.0, -1.0, -1.0), (20, 20, 20), 0.1)
    backend = BACKENDS.make("geometric", grid, ROBOT)
    dist = distance_field(grid, jnp.zeros(grid.shape, bool))[None]
    q = jnp.asarray(np.array([[0.0, -1.0, 1.0, 0.0, 0.0, 0.0]] * 2, np.float32))[None]
    ex = backend(q, jnp.array([2], jnp.int32), GeometricWorld(true_dist=dist),
                 jax.random.split(jax.random.key(0), 1))
    localizer = LOCALIZERS.make("cpf", grid, ROBOT, config=PLAIN)
    assert localizer.needs_signals
    with pytest.raises(ValueError, match="needs a backend with joint signals"):
        localizer(ex, jnp.zeros((1,) + grid.shape, bool), jax.random.split(jax.random.key(1), 1))


def test_conf_contact_cpf_composes_into_the_library_config():
    from hydra import compose, initialize_config_dir

    from experiments.runner import config as C

    overrides = ["contact=cpf", "contact.residual_std=[1,1,1,0.2,0.2,0.2]",
                 "contact.estimate=cluster", "contact.link_estimator=false"]
    with initialize_config_dir(config_dir=str(C.CONFIG_DIR), version_base="1.3"):
        spec = C.to_spec(compose(config_name="config", overrides=overrides), output_dir="o")
    assert spec.contact.name == "cpf"
    assert spec.contact.config == CPFConfig(residual_std=(1.0, 1.0, 1.0, 0.2, 0.2, 0.2),
                                            estimate="cluster", link_estimator=False)
    with initialize_config_dir(config_dir=str(C.CONFIG_DIR), version_base="1.3"):
        bad = compose(config_name="config", overrides=["contact=cpf", "contact.estimate=mean"])
    with pytest.raises(ValueError, match="contact.estimate='mean'"):
        C.to_spec(bad, output_dir="o")
