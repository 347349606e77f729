"""experiments/device/: the driver's stages on the CPU at tiny size, and unpack.sh on archives
shaped like the driver's (no GPU needed)."""

import os
import shutil
import subprocess
import sys
import tarfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
DEVICE = ROOT / "experiments" / "device"
SCRIPT = DEVICE / "unpack.sh"


def _write(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def _pack(archive: Path, root: Path, *members: str) -> None:
    with tarfile.open(archive, "w:gz") as tar:
        for m in members:
            tar.add(root / m, arcname=m)


def _unpack(repo: Path, files_at: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(SCRIPT), str(files_at)], cwd=repo, capture_output=True,
                          text=True)


@pytest.fixture
def repo(tmp_path):
    repo = tmp_path / "repo"
    old = repo / "results/checkpoints/cnn/shelf"
    _write(old / "model.json", '{"old": true}')
    _write(old / "params/d/stale", "old bytes")
    _write(repo / "results/checkpoints/cnn/pipes/model.json", '{"pipes": true}')
    _write(repo / "results/tables/table1_sweep/sweep_wall.txt", "pipes/chs rc=0 wall_s=1\n")
    return repo


def test_a_checkpoint_replaces_the_old_one_whole_and_trials_land_in_the_sweep(repo, tmp_path):
    made, files_at = tmp_path / "device", tmp_path / "files_at"
    files_at.mkdir()
    _write(made / "results/checkpoints/cnn/shelf/model.json", '{"new": true}')
    _write(made / "results/checkpoints/cnn/shelf/params/d/fresh", "new bytes")
    _write(made / "results/predictors/cnn_shelf.json", "{}")
    _pack(tmp_path / "ckpt_cnn_shelf.tgz", made, "results/checkpoints/cnn/shelf")
    with tarfile.open(files_at / "archives-1.tar", "w") as tar:  # as lib.sh's bundle sends it
        tar.add(tmp_path / "ckpt_cnn_shelf.tgz", arcname="ckpt_cnn_shelf.tgz")
    _pack(files_at / "predictors.tgz", made, "results/predictors")
    job = made / "results/device/sweep/shelf-chs-cnn"
    for name in ("trials.parquet", "store_meta.json", ".hydra/config.yaml"):
        _write(job / name, name)
    _write(made / "results/device/sweep/pipes-chs/store_parts/part-0", "cut")  # no trials yet
    _write(made / "results/device/sweep_wall.txt", "shelf/chs@cnn rc=0 wall_s=2\n")
    _write(made / "results/bench/world_nvidia-h100.json", "{}")
    _write(made / "results/bench/world_cpu-x86.json", "{}")
    _pack(files_at / "results.tgz", made, "results/device", "results/bench")

    r = _unpack(repo, files_at)
    assert r.returncode == 0, r.stderr
    ckpt = repo / "results/checkpoints/cnn/shelf"
    assert (ckpt / "model.json").read_text() == '{"new": true}'
    assert (ckpt / "params/d/fresh").is_file() and not (ckpt / "params/d/stale").exists()
    assert (repo / "results/checkpoints/cnn/pipes/model.json").read_text() == '{"pipes": true}'
    assert (repo / "results/predictors/cnn_shelf.json").is_file()
    sweep = repo / "results/tables/table1_sweep"
    assert (sweep / "shelf-chs-cnn/config.yaml").read_text() == ".hydra/config.yaml"
    assert not (sweep / "pipes-chs").exists() and "skip pipes-chs" in r.stdout
    assert (sweep / "sweep_wall.txt").read_text().splitlines() == [
        "pipes/chs rc=0 wall_s=1", "shelf/chs@cnn rc=0 wall_s=2"]
    assert (repo / "results/bench/world_nvidia-h100.json").is_file()
    assert not (repo / "results/bench/world_cpu-x86.json").exists()


def test_the_archives_travel_bundled_under_the_size_limit(tmp_path):
    """At most 8 files come back from a call: bundle() packs the checkpoint and data archives
    into tars under 15 MiB each."""
    out = tmp_path / "out"
    out.mkdir()
    names = ["ckpt_cnn_pipes.tgz", "ckpt_cnn_shelf.tgz", "data_pipes.tgz", "data_shelf.tgz"]
    for name in names:
        (out / name).write_bytes(os.urandom(6 << 20))
    (out / "results.tgz").write_bytes(b"r")
    body = "\n".join(_function(DEVICE / "lib.sh", "bundle"))
    r = subprocess.run(["bash", "-c", f"{body}\nbundle"], env={**os.environ, "OUT": str(out)},
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["archives-1.tar", "archives-2.tar",
                                                     "results.tgz"]
    inside = []
    for tar_path in sorted(out.glob("archives-*.tar")):
        assert tar_path.stat().st_size < 16 << 20
        with tarfile.open(tar_path) as tar:
            inside += tar.getnames()
    assert sorted(inside) == sorted(names)


def _function(script: Path, name: str) -> list[str]:
    lines = script.read_text().splitlines()
    start = lines.index(f"{name}() {{")
    return lines[start:lines.index("}", start) + 1]


def test_an_archive_without_its_checkpoint_is_refused(repo, tmp_path):
    made, files_at = tmp_path / "device", tmp_path / "files_at"
    files_at.mkdir()
    _write(made / "results/checkpoints/cnn/other/model.json", "{}")
    _pack(files_at / "ckpt_cnn_shelf.tgz", made, "results/checkpoints/cnn/other")
    r = _unpack(repo, files_at)
    assert r.returncode == 1 and "holds no cnn/shelf checkpoint" in r.stderr


def test_an_empty_folder_is_an_error(repo, tmp_path):
    r = _unpack(repo, tmp_path)
    assert r.returncode == 1 and "no results.tgz" in r.stderr


def _driver(cwd: Path, out: Path, *args: str, **env) -> subprocess.CompletedProcess:
    out.mkdir(parents=True, exist_ok=True)
    path = f"{Path(sys.executable).parent}:{os.environ['PATH']}"
    return subprocess.run(["bash", str(cwd / "experiments/device/run.sh"), *args], cwd=cwd,
                          capture_output=True, text=True, timeout=900,
                          env={**os.environ, "PATH": path, "SKIP_WHEELS": "1", "OUT": str(out),
                               "JAX_PLATFORMS": "cpu", **env})


def _checkout(tmp_path: Path) -> Path:
    """The code, configs and shipped scenes in a scratch folder: the driver writes results/."""
    repo = tmp_path / "checkout"
    for part in ("blindjax", "experiments", "conf", "results/scenes"):
        shutil.copytree(ROOT / part, repo / part, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", repo)
    return repo


def test_an_unknown_stage_is_named_and_fails_the_call(tmp_path):
    repo = _checkout(tmp_path)
    r = _driver(repo, tmp_path / "out", "60", "nonsense", "world")
    assert r.returncode == 1
    assert "unknown stage nonsense" in r.stdout and "skip world: an earlier stage failed" in r.stdout
    assert (tmp_path / "out/results.tgz").is_file()


def test_a_train_stage_without_time_is_skipped_and_its_state_stays_on_the_machine(tmp_path):
    repo = _checkout(tmp_path)
    _write(repo / "results/device/train/cnn/pipes/1/state", "optimizer bytes")
    _write(repo / "results/device/train_logs/cnn-pipes.log", "an earlier call's log")
    out = tmp_path / "out"
    # 60 s leave less than TRAIN_RESERVE_S (120) for training
    r = _driver(repo, out, "60", "train:cnn,diffusion:pipes,shelf:auto")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "skip train cnn,diffusion:pipes,shelf" in r.stdout
    with tarfile.open(out / "results.tgz") as tar:
        names = tar.getnames()
    assert "results/device/train_logs/cnn-pipes.log" in names
    assert not any(n.startswith("results/device/train/") for n in names)


def test_a_later_call_puts_the_machines_trained_checkpoints_back_and_returns_them(tmp_path):
    repo = _checkout(tmp_path)
    # the call's fresh copy of the checkout has the committed checkpoint; an earlier call's
    # training left its own beside the training state
    _write(repo / "results/checkpoints/cnn/pipes/model.json", '{"committed": true}')
    _write(repo / "results/device/train/trained/cnn/pipes/model.json", '{"trained": true}')
    _write(repo / "results/device/train/trained/cnn/pipes/params/p", "trained bytes")
    out = tmp_path / "out"
    r = _driver(repo, out, "60", "compare:cnn:pipes")
    # no train stage has run on this machine: nothing to compare against
    assert r.returncode == 1 and "compare: no results/device/train/shipped_checkpoints" in r.stdout
    assert (repo / "results/checkpoints/cnn/pipes/model.json").read_text() == '{"trained": true}'
    with tarfile.open(out / "archives-1.tar") as bundle:
        bundle.extract("ckpt_cnn_pipes.tgz", tmp_path)
    with tarfile.open(tmp_path / "ckpt_cnn_pipes.tgz") as tar:
        assert "results/checkpoints/cnn/pipes/params/p" in tar.getnames()


def test_a_bare_call_names_its_usage(tmp_path):
    r = subprocess.run(["bash", str(DEVICE / "run.sh")], capture_output=True, text=True)
    assert r.returncode != 0 and "usage: run.sh DEADLINE_S STAGE" in r.stderr


@pytest.mark.slow
def test_a_sweep_stage_dry_runs_on_the_cpu_and_unpacks(tmp_path):
    repo = _checkout(tmp_path)
    _write(repo / "results/bench/world_nvidia-h100.json", "{}")  # committed before the call
    out = tmp_path / "out"
    r = _driver(repo, out, "600", "sweep:pipes/chs", N="1", BATCH="1")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "pipes chs+none: 1 trials" in r.stdout
    with tarfile.open(out / "results.tgz") as tar:
        names = tar.getnames()
    assert "results/device/sweep/pipes-chs/trials.parquet" in names
    assert "results/device/sweep/pipes-chs/compile.json" in names
    assert any(n.startswith("results/device/table1") for n in names)
    assert "results/bench/world_nvidia-h100.json" not in names  # a shipped file stays here
    assert any(n.startswith("results/bench/cold_start_cpu-") for n in names)  # this call's
    target = tmp_path / "target"
    target.mkdir()
    u = _unpack(target, out)
    assert u.returncode == 0, u.stderr
    assert (target / "results/tables/table1_sweep/pipes-chs/trials.parquet").is_file()
    assert not list((target / "results/bench").glob("*cpu-*"))  # a dry run's JSON stays out


def _stale_job(repo: Path, name: str, **loop) -> Path:
    """A finished job's settings as experiment=table1 gives them now, with `loop` changed."""
    import json

    from experiments.stale_jobs import current_key

    domain, planner = name.split("-")
    meta = current_key(domain, planner, "none", "table1")
    meta["loop"].update(loop)
    _write(repo / "done" / name / "store_meta.json", json.dumps(meta))
    return repo / "done" / name


def test_a_stale_stage_with_every_job_current_runs_nothing(tmp_path):
    repo = _checkout(tmp_path)
    _stale_job(repo, "pipes-chs")
    r = _driver(repo, tmp_path / "out", "60", "stale:done")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "stale:done: every job is current" in r.stdout


@pytest.mark.slow
def test_a_stale_stage_runs_the_stale_jobs_again(tmp_path):
    repo = _checkout(tmp_path)
    _stale_job(repo, "pipes-chs", max_iters=3)  # ran with other settings: to run again
    _stale_job(repo, "pipes-cmax")
    r = _driver(repo, tmp_path / "out", "600", "stale:done", N="1", BATCH="1")
    assert r.returncode == 0, r.stdout + r.stderr
    assert "stale:done: pipes/chs " in r.stdout and "pipes/cmax" not in r.stdout
    assert (repo / "results/device/sweep/pipes-chs/trials.parquet").is_file()
    assert not (repo / "results/device/sweep/pipes-cmax").exists()


def test_a_job_past_the_deadline_is_skipped_not_recorded(tmp_path):
    repo = _checkout(tmp_path)
    r = _driver(repo, tmp_path / "out", "1", "sweep:pipes/chs")
    assert r.returncode == 0 and "skip pipes/chs" in r.stdout
    assert not (repo / "results/device/sweep_wall.txt").exists()
