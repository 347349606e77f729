"""experiments.stale_jobs: a finished job's recorded settings against what the preset composes
today, on job directories written here and on the committed Table I jobs."""

import json
from pathlib import Path

import pytest

from experiments import stale_jobs as S
from experiments.runner.store import META_FILE, setting_changes

SWEEP = Path(__file__).resolve().parents[2] / "results" / "tables" / "table1_sweep"


def _job(tmp_path, name, meta):
    job = tmp_path / name
    job.mkdir()
    (job / META_FILE).write_text(json.dumps(meta))
    return job


def test_setting_changes_lists_every_changed_leaf():
    before = {"a": 1, "b": {"c": 2, "d": [1, 2]}, "gone": 0}
    after = {"a": 1, "b": {"c": 3, "d": [1, 2]}, "new": "x"}
    assert setting_changes(before, after) == ["b.c: 2 -> 3", "gone: 0 -> '<absent>'",
                                            "new: '<absent>' -> 'x'"]


def test_a_changed_setting_is_named_and_an_unused_one_is_not(tmp_path, capsys):
    now = S.current_key("pipes", "chs", "none", "table1")
    assert S.check(_job(tmp_path, "same", now), "table1") == []
    old = json.loads(json.dumps(now))
    old["loop"]["max_iters"] = 10
    old["planner"]["config"]["beta"] = 7.0  # CHS does not read c_W without a predictor
    stale = _job(tmp_path, "stale", old)
    assert S.check(stale, "table1") == ["loop.max_iters: 10 -> 20"]
    assert S.main([str(tmp_path / "same"), str(stale), "--specs"]) == 1
    assert capsys.readouterr().out == "pipes/chs\n"


def test_a_learned_predictors_weights_and_beta_count(tmp_path):
    now = S.current_key("shelf", "chs", "cnn", "table1")
    old = json.loads(json.dumps(now))
    old["planner"]["config"]["beta"] = 1.0
    old["predictor"]["weights_sha256"] = "0" * 64
    changed = S.check(_job(tmp_path, "old", old), "table1")
    assert changed == ["planner.config.beta: 1.0 -> 3.0",
                       f"predictor.weights_sha256: {'0' * 64!r} -> "
                       f"{now['predictor']['weights_sha256']!r}"]
    assert S.spec_of(tmp_path / "old") == "shelf/chs@cnn:predictor=cnn"


def test_a_job_without_settings_or_directory_is_reported(tmp_path, capsys):
    (tmp_path / "bare").mkdir()
    assert S.main([str(tmp_path / "bare")]) == 1
    assert "no store_meta.json" in capsys.readouterr().out
    with pytest.raises(SystemExit, match="not a job directory: .*nowhere"):
        S.main([str(tmp_path / "nowhere")])


@pytest.mark.parametrize("job", ["pipes-chs", "pipes-cmax", "pipes-wunknown", "pipes-freespace",
                                 "shelf-chs", "shelf-cmax", "shelf-wunknown", "shelf-freespace"])
def test_the_committed_predictor_free_table_rows_are_current(job):
    """A default that changes what experiment=table1 runs for these rows makes the committed
    table stale: run the rows again (or say why not) in the same change."""
    assert S.check(SWEEP / job, "table1") == []
