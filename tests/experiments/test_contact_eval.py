"""experiments.contact_eval: no ground truth reaches an estimator (its estimates do not change
when the truth is altered, and the oracle's do, so the check can fail), the uniform source's
known free is the completed approach's certified free space and holds none of the obstacle,
the variants, and tiny end-to-end runs of each source that write their record and figure."""

import dataclasses
import json
import re

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import blindjax.robot as R
from blindjax.contact.cpf import CPFConfig, CPFLocalizer
from blindjax.contact.oracle import OracleLocalizer
from blindjax.contact.posterior import PosteriorConfig, PosteriorLocalizer
from blindjax.errors import ConfigError
from blindjax.world import certified_free
from blindjax.world.scenes import PipesConfig
from experiments import contact_eval as ce
from experiments.runner.app import compose
from experiments.runner.config import CONTACT_EVAL_KEYS
from experiments.runner.contact_bounds import (
    BOUNDS,
    REACH,
    bound_errors,
    refinement_reach,
    summarize_bounds,
)

ROBOT = R.ur10e()


@pytest.fixture(scope="module")
def uniform():
    grid, groups, drawn = ce.uniform_batches(ROBOT, 4, 3, 4)
    assert len(groups) == 1 and drawn >= 4
    return groups[0]


def _altered_truth(ex):
    """The same execution with a false truth: every point moved 0.5 m, every link changed."""
    t = ex.truth
    link = jnp.where(t.contact_link == 6, 1, t.contact_link + 1)
    return ex.replace(truth=t.replace(contact_point=t.contact_point + 0.5, contact_link=link,
                                      first_link=link))


def _estimates(localizer, ex, grid):
    b = ex.contact.shape[0]
    keys = jax.random.split(jax.random.key(0), b)
    est = localizer(ex, jnp.zeros((b,) + grid.shape, bool), keys)
    return np.asarray(est.point), np.asarray(est.link)


def test_no_estimator_reads_the_truth(uniform):
    grid, ex = uniform
    altered = _altered_truth(ex)
    for localizer in (PosteriorLocalizer(grid, ROBOT, PosteriorConfig()),
                      CPFLocalizer(grid, ROBOT, ce.variant_config(CPFConfig(n_particles=16),
                                                                  ("admissible", "unexplored")))):
        (p0, l0), (p1, l1) = _estimates(localizer, ex, grid), _estimates(localizer, altered, grid)
        np.testing.assert_array_equal(p0, p1)
        np.testing.assert_array_equal(l0, l1)
    # the check can fail: the oracle reads the truth, and its estimates move with it
    oracle = OracleLocalizer(grid, ROBOT)
    assert not np.allclose(_estimates(oracle, ex, grid)[0], _estimates(oracle, altered, grid)[0],
                       atol=0.1)


def test_uniform_known_free_is_the_approach_certified_free_and_misses_the_obstacle(uniform):
    grid, ex = uniform
    free = np.asarray(ex.free)
    for i in range(ex.contact.shape[0]):
        # rebuilt from the executed motion alone (the completed edges end at q_end along q̇)
        qd = np.asarray(ex.signals.qd[i, -1], np.float64)
        u = qd / np.linalg.norm(qd)
        q_end = np.asarray(ex.q_end[i], np.float64)
        steps = np.arange(ce.APPROACH_EDGES, -1, -1) * ce.APPROACH_RAD
        path = np.concatenate([q_end - steps[:, None] * u, (q_end + ce.APPROACH_RAD * u)[None]])
        want = np.asarray(certified_free(grid, ROBOT, jnp.asarray(path, jnp.float32),
                                         ce.APPROACH_EDGES))
        np.testing.assert_array_equal(free[i], want)
        assert free[i].sum() > 100
        # the obstacle the contact is with (from the truth, in the test only) is not free
        occ = ce._obstacle_voxels(grid, np.asarray(ex.truth.contact_point[i], np.float64),
                                  np.asarray(_normal_at(ex, i), np.float64))
        idx = np.floor((occ - np.asarray(grid.origin)) / grid.voxel_size).astype(int)
        assert len(idx) > 0 and not free[i][tuple(idx.T)].any()
        # and the stop is past the end of the completed edges, moving along q̇
        back = np.asarray(ex.q_col[i], np.float64) - q_end
        assert np.dot(back, u) > 0 and np.allclose(back, np.dot(back, u) * u, atol=1e-4)


def _normal_at(ex, i):
    points, normals = R.surface_points(ROBOT, ex.q_col[i])
    return normals[jnp.argmin(jnp.linalg.norm(points - ex.truth.contact_point[i], axis=-1))]


def test_variants_switch_exactly_their_refinements():
    assert set(ce.VARIANTS) == {"all", "none", "admissible only", "unexplored only",
                                "link_estimator only", "admissible+unexplored"}
    for base in (CPFConfig(), PosteriorConfig()):
        for name, on in ce.VARIANTS.items():
            config = ce.variant_config(base, on)
            for r in ce.REFINEMENTS:
                assert getattr(config, r) == (r in on), (name, r)


def _check_record(tmp_path, record, source, keys):
    files = sorted(p.name for p in tmp_path.iterdir())
    assert any(f.endswith(".json") for f in files) and any(f.endswith(".png") for f in files)
    saved = json.loads((tmp_path / [f for f in files if f.endswith(".json")][0]).read_text())
    assert saved["source"] == source and saved["device"] == record["device"]
    assert len(saved["noise_model"]["posterior_residual_std"]) == 6
    for k in keys:
        table = saved["results"][k]
        for name in ("cpf none", "cpf all", "posterior none", "posterior all"):
            v = table["variants"][name]
            assert v["n"] == saved["contacts"][k] > 0
            assert 0 <= v["within_2cm"] <= v["within_4cm"] <= 1 and v["median_error_m"] >= 0
            assert sum(s["n"] for s in v["per_link"].values()) == v["n"]
        for e in ("cpf", "posterior"):
            assert table["gain_points"][e] == pytest.approx(100 * (
                table["variants"][f"{e} all"]["within_4cm"]
                - table["variants"][f"{e} none"]["within_4cm"]), abs=0.05)
    return saved


def test_the_app_defaults_to_every_variant_and_refuses_unknown_ones(tmp_path):
    assert dict((k, d) for k, _, d in CONTACT_EVAL_KEYS)["variants"] == tuple(ce.VARIANTS)
    opts = ce.options(compose("contact_eval", [f"out={tmp_path}", "domain=shelf",
                                               "domain.preset=v1"]))
    assert opts["variants"] == tuple(ce.VARIANTS) and opts["domains"] == ("shelf",)
    for args, message in [(["source=real"], "config key source='real': must be loop or uniform"),
                          (["contacts=0"], "config key contacts=0: must be >= 1"),
                          (["variants=[none,most]"], "config key variants=['none', 'most']"),
                          (["estimators=[]"], "config key estimators=[]: must be a non-empty"),
                          (["domain.clearance=-1"], "config key domain.clearance=-1.0")]:
        with pytest.raises(ConfigError, match=re.escape(message)):
            ce.options(compose("contact_eval", args + [f"out={tmp_path}"]))


@pytest.mark.slow  # ~1-2 min on 2 CPU cores: the localizers compile
def test_a_tiny_uniform_run_writes_its_record_and_figure(tmp_path):
    record = ce.run("uniform", contacts=4, seed=1, batch=4, particles=16, out=tmp_path,
                    variants=("none", "all"))
    saved = _check_record(tmp_path, record, "uniform", ["all"])
    assert saved["complete"] and "bounds" in saved
    jax.clear_caches()


def test_a_run_cut_short_keeps_the_estimators_it_finished(tmp_path, monkeypatch):
    """A deadline that ends the call during the second estimator leaves the first one's
    results in the record, marked incomplete."""
    evaluate, calls = ce.evaluate, []

    def cut_on_the_second(robot, groups, estimators, seed):
        calls.append(tuple(estimators))
        if len(calls) == 2:
            raise KeyboardInterrupt("the stage's deadline")
        return evaluate(robot, groups, estimators, seed)

    monkeypatch.setattr(ce, "evaluate", cut_on_the_second)
    with pytest.raises(KeyboardInterrupt):
        ce.run("uniform", contacts=3, seed=1, batch=3, particles=8, out=tmp_path,
               variants=("none",), estimators=("cpf", "posterior"), make_figure=False)
    saved = json.loads(next(tmp_path.glob("uniform_*.json")).read_text())
    assert calls == [("cpf none",), ("posterior none",)]
    assert not saved["complete"] and list(saved["results"]["all"]["variants"]) == ["cpf none"]
    assert saved["contacts"] == {"all": 3} and list(saved["settings"]) == ["cpf none"]
    jax.clear_caches()


@pytest.mark.slow  # a few minutes on 2 CPU cores: CHS plans, then the localizers compile
def test_a_tiny_loop_run_writes_its_record_and_figure(tmp_path):
    """Through the Hydra app's compose path: the domain group's settings reach the scenes."""
    record = ce.main(["source=loop", "contacts=2", "seed=0", "batch=2", "particles=16",
                      f"out={tmp_path}", "variants=[none,all]", "domain=pipes",
                      "domain.max_blockers=5"])
    _check_record(tmp_path, record, "loop", ["pipes"])
    assert record["domain_configs"]["pipes"] == dataclasses.asdict(PipesConfig(max_blockers=5))
    jax.clear_caches()


@pytest.mark.slow
@pytest.mark.skipif(jax.default_backend() == "cpu",
                    reason="the mjx source steps MuJoCo-MJX: minutes per contact on a CPU")
def test_a_tiny_mjx_run_writes_its_record_and_figure(tmp_path):
    record = ce.run("mjx", contacts=2, seed=0, batch=4, particles=16, out=tmp_path,
                    variants=("none", "all"), domains=("pipes",))
    _check_record(tmp_path, record, "mjx", ["pipes"])
    jax.clear_caches()


def test_the_bounds_hold_the_posterior_and_order_as_ceilings(uniform):
    grid, ex = uniform
    found = bound_errors(ROBOT, [(grid, ex)])
    # "decided" is the posterior estimator itself, computed here along another path
    point, _ = _estimates(PosteriorLocalizer(grid, ROBOT, PosteriorConfig()), ex, grid)
    err = np.linalg.norm(point - np.asarray(ex.truth.contact_point), axis=-1)
    np.testing.assert_allclose(found["decided"], err, atol=1e-6)
    # a perfect decision among the candidates is never worse than the rule's
    assert np.all(found["best of top_k"] <= found["decided"] + 1e-9)
    assert np.all(found["true link, best of top_k"] <= found["true link"] + 1e-9)
    # and it reads the truth: a false truth moves it (the estimator above does not move)
    moved = bound_errors(ROBOT, [(grid, _altered_truth(ex))])
    assert not np.allclose(moved["true link"], found["true link"])
    table = summarize_bounds(found)
    assert set(table) == set(BOUNDS)
    assert 0.0 <= table["decided"]["within_4cm"] <= table["best of top_k"]["within_4cm"]


def test_bounds_with_the_true_link_decide_on_that_link(uniform):
    """Told the true link, the decided sample lies on it: the distance to the truth is at least
    the distance from the truth to that link's nearest surface sample, checked by brute force."""
    grid, ex = uniform
    found = bound_errors(ROBOT, [(grid, ex)])
    link = np.asarray(ex.truth.contact_link)
    for i in range(len(link)):
        points, _ = R.surface_points(ROBOT, ex.signals.q[i, -1])
        on = np.asarray(ROBOT.surface_link) == link[i]
        d = np.linalg.norm(np.asarray(points) - np.asarray(ex.truth.contact_point[i]), axis=-1)
        assert found["true link, best of top_k"][i] >= d[on].min() - 1e-6
        assert np.abs(d[on] - found["true link"][i]).min() < 1e-5  # a sample of that link


def test_refinement_reach_counts_the_bare_posteriors_misses_and_reads_the_truth(uniform):
    grid, ex = uniform
    reach = refinement_reach(ROBOT, [(grid, ex)])
    assert set(reach) == set(REACH) | {"n"} and reach["n"] == int(np.sum(ex.contact))
    # the misses are those of the posterior without refinements, run as the estimator
    bare = PosteriorConfig(admissible=False, unexplored=False)
    point, _ = _estimates(PosteriorLocalizer(grid, ROBOT, bare), ex, grid)
    err = np.linalg.norm(point - np.asarray(ex.truth.contact_point), axis=-1)
    assert reach["misses"] == pytest.approx(np.mean(err[np.asarray(ex.contact)] >= 0.04))
    assert reach["misses a refinement disfavours"] <= reach["misses"]
    moved = refinement_reach(ROBOT, [(grid, _altered_truth(ex))])
    assert moved["misses"] == 1.0  # every point 0.5 m off: all missed


@pytest.mark.parametrize("n, batch, want", [(300, 200, (2, 150)), (301, 200, (2, 151)),
                                            (2, 4, (1, 2)), (400, 200, (2, 200)),
                                            (401, 200, (3, 134))])
def test_mjx_contacts_come_in_the_fewest_groups_of_one_size(n, batch, want):
    groups, size = ce.equal_groups(n, batch)
    assert (groups, size) == want
    assert size <= batch and groups * size >= n and (groups - 1) * size < n


def test_equal_groups_refuse_an_empty_request():
    with pytest.raises(ValueError, match="contacts \\(0\\)"):
        ce.equal_groups(0, 200)
