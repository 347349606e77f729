"""The Hydra runner end to end on the fast `empty` domain: rows, resume, determinism, errors."""

import contextlib
import dataclasses
import io
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import pyarrow.parquet as pq
import pytest
from hydra import compose, initialize_config_dir

from blindjax.loop import LoopConfig
from blindjax.world.scenes.shelf import PRESETS
from experiments.runner import job as R
from experiments.runner.config import CONFIG_DIR, check_config_yaml, to_spec

ROOT = Path(__file__).resolve().parents[2]
TIMING = {"plan_s", "plan_wall_s", "exec_s", "pred_s", "total_s", "batch_wall_s", "n_devices"}


def spec_for(out, *overrides):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        # a generous wall-clock limit: the determinism checks must not race the 5 s timeout
        cfg = compose("config", overrides=["~experiment", "domain=empty",
                                           "loop.plan_timeout_s=120", *overrides])
    return to_spec(cfg, output_dir=str(out))


def rows(path):
    table = pq.read_table(Path(path) / "trials.parquet").to_pylist()
    return sorted(table, key=lambda r: r["scene_index"])


BAR = {}  # the first run's progress bar, as printed


@pytest.fixture(scope="module")
def first_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("job")
    with contextlib.redirect_stderr(io.StringIO()) as err:
        R.run_job(spec_for(out, "n_scenes=3", "batch_size=2"), progress=True)
    BAR["frames"] = [f.strip() for f in err.getvalue().replace("\n", "\r").split("\r") if "|" in f]
    return out


def test_the_bar_counts_trials_as_they_end(first_run):
    """Each scene of the empty domain ends in its first iteration: the bar counts the batch's
    trials then, with no lane left working, before the batch returns."""
    frames = BAR["frames"]
    first = next(f for f in frames if "iteration=1" in f)
    assert "2/3" in first and "working=0/2" in first, first
    assert "3/3" in frames[-1] and "working=0/1" in frames[-1], frames[-1]


def test_a_job_writes_one_row_per_scene(first_run):
    got = rows(first_run)
    assert [r["scene_index"] for r in got] == [0, 1, 2]
    for r in got:
        assert r["success"] and r["failure"] == "" and r["num_contacts"] == 0
        assert r["domain"] == "empty" and r["planner"] == "chs" and r["predictor"] == "none"
        assert r["total_s"] == pytest.approx(r["plan_s"] + r["exec_s"] + r["pred_s"])
        assert r["plan_wall_s"] >= r["plan_s"] > 0
    assert len({r["scene_seed"] for r in got}) == 3


def test_a_job_records_where_its_compile_time_went(first_run):
    """compile.json: the first plan's wait and XLA's seconds, and what the cold-start bench
    makes of it (two batch shapes here, 2 + 1 scenes: two compiles of the search)."""
    from experiments.benchmarks import cold_start as bench_cold_start

    record = json.loads((first_run / R.COMPILE_RECORD).read_text())
    assert 0 < record["first_plan_s"] <= record["wall_s"]
    assert record["compile_s"] > 0 and record["trials_run"] == 3 and record["platform"] == "cpu"
    key, entry = bench_cold_start.entry_of(first_run)
    assert key == "empty/chs+none n=3"
    assert entry["search_variants"] == 2 and entry["search_compile_s"] > 0


def test_rerun_skips_finished_trials_and_results_are_deterministic(first_run, tmp_path):
    before = rows(first_run)
    R.run_job(spec_for(first_run, "n_scenes=3", "batch_size=2"), progress=False)
    assert rows(first_run) == before  # nothing rerun, nothing duplicated
    # one scene per batch (the first run had 2 + 1): the batch a scene runs in changes nothing
    R.run_job(spec_for(tmp_path, "n_scenes=3", "batch_size=1"), progress=False)
    again = rows(tmp_path)
    strip = lambda rs: [{k: v for k, v in r.items() if k not in TIMING} for r in rs]  # noqa: E731
    assert strip(again) == strip(before)  # same seed: same rows but the timing columns


def test_a_killed_job_resumes_without_losing_or_duplicating(tmp_path):
    cmd = [sys.executable, "-m", "experiments.run", "~experiment", "domain=empty", "n_scenes=3",
           "batch_size=1", "loop.plan_timeout_s=120", f"hydra.run.dir={tmp_path}"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    parts = tmp_path / "trials_parts"
    deadline = time.time() + 400
    while time.time() < deadline and not (parts.exists() and any(parts.glob("*.parquet"))):
        time.sleep(0.5)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    n_before = len(list(parts.glob("*.parquet")))
    assert 1 <= n_before
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, timeout=600)
    got = rows(tmp_path)
    assert [r["scene_index"] for r in got] == [0, 1, 2]


def test_unregistered_stage_and_bad_override_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown predictor 'gpt'; registered: cnn, diffusion, "
                                         "none"):
        R.Job(spec_for(tmp_path, "predictor.name=gpt"))
    proc = subprocess.run([sys.executable, "-m", "experiments.run", "~experiment",
                           "loop.eps=fast"], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode != 0 and "loop.eps" in proc.stderr


@pytest.mark.slow
def test_submitit_local_runs_a_two_job_sweep(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    cmd = [sys.executable, "-m", "experiments.run", "-m", "~experiment", "domain=empty",
           "seed=1,2", "n_scenes=1", "hydra/launcher=submitit_local",
           f"hydra.sweep.dir={tmp_path}", "hydra.launcher.timeout_min=20"]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True, timeout=1200)
    tables = sorted(tmp_path.rglob("trials.parquet"))
    assert len(tables) == 2
    assert len({rows(t.parent)[0]["scene_seed"] for t in tables}) == 2  # each job its own seed


@pytest.mark.slow
def test_jobs_side_by_side_give_the_trials_of_a_job_alone_and_a_failure_names_its_job(tmp_path):
    """hydra/launcher=joblib runs a sweep's jobs in parallel processes: the job that is refused
    is named in one line, the other keeps its trial, the one its job run alone gives."""
    cmd = [sys.executable, "-m", "experiments.run", "-m", "~experiment", "domain=empty",
           "n_scenes=1,0", "seed=3", "loop.plan_timeout_s=120", "hydra/launcher=joblib",
           "hydra.launcher.n_jobs=2", f"hydra.sweep.dir={tmp_path / 'sweep'}"]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=1200)
    assert proc.returncode != 0
    assert ("job failed: domain=empty,loop.plan_timeout_s=120,n_scenes=0,seed=3: ValueError: "
            "config key n_scenes=0: must be >= 1") in proc.stdout + proc.stderr
    tables = sorted((tmp_path / "sweep").rglob("trials.parquet"))
    assert [t.parent.name for t in tables] == ["domain=empty,loop.plan_timeout_s=120,n_scenes=1,seed=3"]
    R.run_job(spec_for(tmp_path / "alone", "seed=3", "n_scenes=1"))
    strip = lambda rs: [{k: v for k, v in r.items() if k not in TIMING} for r in rs]  # noqa: E731
    assert strip(rows(tables[0].parent)) == strip(rows(tmp_path / "alone"))


def test_devices_beyond_the_local_count_is_a_clear_error():
    n = len(jax.local_devices())
    assert R.job_mesh(1) is None
    with pytest.raises(ValueError, match=f"devices={n + 1}: only {n} local"):
        R.job_mesh(n + 1)


def test_a_refused_setting_is_one_line_without_a_traceback_unless_asked():
    cmd = [sys.executable, "-m", "experiments.run", "~experiment", "domain=empty", "contact=cpf",
           "contact.n_particles=0"]
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines()[-1] == ("error: config key contact.n_particles=0: "
                                                    "must be an int >= 1")
    assert "Traceback" not in proc.stderr
    full = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300,
                          env={**env, "HYDRA_FULL_ERROR": "1"})
    assert full.returncode != 0 and "Traceback" in full.stderr and "SettingError" in full.stderr


def test_a_malformed_config_file_is_one_line_naming_its_file_and_line(tmp_path):
    (tmp_path / "planner").mkdir()
    bad = tmp_path / "planner" / "bad.yaml"
    bad.write_text("name: chs\nalpha: [1, 2\n")
    want = (f"error: {bad}:3:1: malformed YAML: expected ',' or ']', but got '<stream end>' "
            "(while parsing a flow sequence at line 2, column 8)")
    for where in (["--config-dir", str(tmp_path)], [f"hydra.searchpath=[file://{tmp_path}]"]):
        proc = subprocess.run([sys.executable, "-m", "experiments.run", "~experiment", *where,
                               "planner=bad"], cwd=ROOT, capture_output=True, text=True,
                              timeout=300)
        assert proc.returncode == 1, proc.stderr
        assert proc.stderr.strip().splitlines() == [want]
    # a directory nobody named is not read, and a well-formed one passes
    check_config_yaml(["planner=chs"])
    bad.write_text("name: chs\nalpha: [1, 2]\n")
    check_config_yaml(["--config-dir", str(tmp_path)])


def test_a_checkpoint_trained_on_other_scene_settings_is_named():
    meta = {"metrics": {"domain_config": dataclasses.asdict(PRESETS["v1"])}}
    differ = R.trained_elsewhere(meta, PRESETS["paper"])
    # the two presets as spelled out in blindjax/world/scenes/shelf.py
    assert differ == {"clearance": (0.04, 0.0), "direct_probability": (0.25, 0.0),
                      "min_partitions": (1, 2), "min_objects": (6, 9), "max_blockers": (2, 12),
                      "blocker_points": (8, 16)}
    assert R.trained_elsewhere(meta, PRESETS["v1"]) == {}
    assert R.trained_elsewhere({"metrics": {}}, PRESETS["paper"]) == {}
    assert R.trained_elsewhere(None, None) == {}


def test_a_checkpoint_whose_maps_followed_another_contact_mark_rule_is_named():
    """The loop's contact_mark is one setting: a data set records the rule its maps followed
    (gen_data's loop.contact_mark), train copies it into the checkpoint, a job compares."""
    meta = {"metrics": {"contact_mark": {"contact_mark": "snapped", "contact_mark_radius_m": 0.03}}}
    assert R.trained_elsewhere(meta, None, LoopConfig()) == {
        "loop.contact_mark": ("snapped", "estimate")}
    assert R.trained_elsewhere(meta, None, LoopConfig(contact_mark="snapped")) == {}
    assert R.trained_elsewhere({"metrics": {}}, None, LoopConfig()) == {}  # not recorded


def test_a_checkpoint_trained_on_another_label_than_the_papers_is_named():
    assert R.trained_elsewhere({"metrics": {"label": "all"}}, None) == {
        "label": ("all", "interacted")}
    assert R.trained_elsewhere({"metrics": {"label": "interacted"}}, None) == {}
