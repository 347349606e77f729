"""experiments/device_unpack.sh on archives shaped like the device scripts' (no GPU needed)."""

import subprocess
import tarfile
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "device_unpack.sh"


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
    _pack(files_at / "ckpt_cnn_shelf.tgz", made, "results/checkpoints/cnn/shelf")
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
