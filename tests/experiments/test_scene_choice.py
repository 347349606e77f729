"""Scene choice: the first solvable candidate per index (against a plain loop over attempts), one
check shape per job, the cache shared by planners, and the shipped Table I choices."""

import hashlib
import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from experiments import choose_scenes
from experiments.runner import job as R
from experiments.runner.config import CONFIG_DIR, to_spec
from experiments.runner.scene_choice import SHIPPED_DIR, SceneChoices


def spec_for(out, *overrides):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["~experiment", *overrides])
    return to_spec(cfg, output_dir=str(out))


def passes(seed: int) -> bool:  # a stand-in solvability: about half the candidates pass
    return hashlib.sha256(str(seed).encode()).digest()[0] < 100


@pytest.fixture
def seed_job(tmp_path, monkeypatch):
    """An `empty`-domain job whose scenes are their seeds and whose check is `passes`."""
    monkeypatch.setattr(R.scene_lib, "sample_seeds", lambda domain, seeds, config: np.asarray(seeds))
    widths, checked = [], []

    def make(*overrides, cache=None):
        job = R.Job(spec_for(tmp_path, "domain=empty", *overrides))
        job.choices = SceneChoices(job.choices.key, [cache] if cache else [], cache)

        def check(seeds):
            widths.append(len(seeds))
            checked.extend(int(x) for x in seeds)
            return np.asarray([passes(int(s)) for s in seeds])
        job._solvable = check
        return job
    make.checked = checked
    return make, widths


def reference_choice(seed, index):
    return next(R.scene_seed(seed, index, a) for a in range(R.MAX_ATTEMPTS)
                if passes(R.scene_seed(seed, index, a)))


def test_each_index_gets_its_first_solvable_candidate_in_rounds_of_one_shape(seed_job):
    make, widths = seed_job
    indices = [3, 0, 7, 12, 5, 9, 1, 4]
    seeds, scenes = make("seed=4").scenes_for(indices)
    assert seeds == [reference_choice(4, i) for i in indices]
    np.testing.assert_array_equal(scenes, seeds)
    assert len(widths) >= 2 and set(widths) == {len(indices)}  # retries, never a new shape


def test_an_index_without_a_solvable_candidate_is_named(seed_job, monkeypatch):
    make, _ = seed_job
    job = make()
    bad = {R.scene_seed(0, 2, a) for a in range(R.MAX_ATTEMPTS)}
    job._solvable = lambda seeds: np.asarray([int(s) not in bad for s in seeds])
    with pytest.raises(RuntimeError, match=f"scene for index 2 in {R.MAX_ATTEMPTS} candidates"):
        job.scenes_for([0, 1, 2])


def test_choices_are_cached_for_every_planner_of_the_domain_and_seed(seed_job, tmp_path):
    make, widths = seed_job
    cache = tmp_path / "cache"
    first, _ = make("planner=chs", cache=cache).scenes_for([0, 1, 2, 3])
    n_checks = len(widths)
    again, _ = make("planner=cmax", cache=cache).scenes_for([2, 3, 0, 1])
    assert again == [first[2], first[3], first[0], first[1]] and len(widths) == n_checks
    partly, _ = make("planner=wunknown", cache=cache).scenes_for([1, 4])  # only 4 is checked
    assert partly == [first[1], reference_choice(0, 4)] and set(widths[n_checks:]) == {2}
    assert first[1] not in make.checked[-2 * (len(widths) - n_checks):]
    other, _ = make("seed=1", cache=cache).scenes_for([0, 1])  # another seed: chosen anew
    assert other == [reference_choice(1, 0), reference_choice(1, 1)]
    make("loop.pop_batch=32", "loop.capacity=65536", cache=cache).scenes_for([0])
    assert len(list(cache.glob("empty-*.json"))) == 3  # seed 0, seed 1, another search


def test_a_damaged_cache_file_is_chosen_again_and_rewritten(seed_job, tmp_path, capsys):
    make, _ = seed_job
    cache = tmp_path / "cache"
    job = make(cache=cache)
    job.scenes_for([0])
    path = cache / job.choices.name
    path.write_text("{not json")
    seeds, _ = make(cache=cache).scenes_for([0, 1])
    assert seeds == [reference_choice(0, 0), reference_choice(0, 1)]
    assert "unreadable" in capsys.readouterr().err
    assert json.loads(path.read_text())["seeds"] == {"0": seeds[0], "1": seeds[1]}


def test_choose_scenes_writes_what_a_job_then_finds(tmp_path, capsys):
    choose_scenes.main(["--out", str(tmp_path), "~experiment", "domain=empty", "n_scenes=3", "batch_size=2"])
    assert "3 empty scenes ->" in capsys.readouterr().out
    job = R.Job(spec_for(tmp_path, "domain=empty", "planner=cmax"))
    shipped = SceneChoices(job.choices.key, [tmp_path], None).lookup(range(4))
    assert sorted(shipped) == [0, 1, 2]
    job.choices = SceneChoices(job.choices.key, [], None)
    assert job.scenes_for([0, 1, 2])[0] == [shipped[i] for i in range(3)]


@pytest.mark.slow
def test_the_real_check_chooses_the_same_scenes_for_every_planner(tmp_path):
    """Nothing learned, every planner's cost is c_dist or infinite: the cache's premise."""
    got = {}
    for planner in ("chs", "cmax", "wunknown"):
        job = R.Job(spec_for(tmp_path, "domain=pipes", f"planner={planner}", "loop.pop_batch=16",
                             "loop.capacity=16384"))
        job.choices = SceneChoices(job.choices.key, [], None)
        got[planner], _ = job.scenes_for(list(range(6)))
    assert got["chs"] == got["cmax"] == got["wunknown"]
    assert any(s != R.scene_seed(0, i, 0) for i, s in enumerate(got["chs"]))  # some retried


@pytest.mark.parametrize("domain", ["pipes", "shelf"])
def test_the_shipped_table1_choices_are_found_by_the_table1_jobs(domain, tmp_path):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=table1", f"domain={domain}"])
    spec = to_spec(cfg, output_dir=str(tmp_path))
    shipped = SceneChoices.for_spec(spec, R.SOLVABLE_STEPS)
    shipped.read_dirs = [SHIPPED_DIR]
    assert sorted(shipped.lookup(range(spec.n_scenes))) == list(range(spec.n_scenes))


@pytest.mark.slow
def test_shipped_choices_are_the_first_solvable_candidates(tmp_path):
    """Index 0..1 of the shipped pipes choice, re-checked candidate by candidate."""
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["experiment=table1", "domain=pipes", "batch_size=1"])
    job = R.Job(to_spec(cfg, output_dir=str(tmp_path)))
    shipped = SceneChoices(job.choices.key, [SHIPPED_DIR], None).lookup([0, 1])
    for i in (0, 1):
        for a in range(R.MAX_ATTEMPTS):
            seed = R.scene_seed(0, i, a)
            ok = job._solvable(R.scene_lib.sample_seeds("pipes", np.asarray([seed], np.uint32),
                                                        job.spec.domain_config))[0]
            assert ok == (seed == shipped[i]), (i, a)
            if ok:
                break
