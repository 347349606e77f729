"""experiments.compare_predictors: the committed split's recorded GPU row from the CPU, the
split it writes against the dense computation, and its errors."""

import json
from pathlib import Path

import numpy as np
import pytest

from blindjax.occupancy import data, metrics
from experiments import compare_predictors

ROOT = Path(__file__).resolve().parents[2]
SHAPE = (4, 5, 6)


def _shard(root, split, start, n, rng):
    bits = {k: rng.random((n,) + SHAPE) < p for k, p in (("free", 0.3), ("contact", 0.05),
                                                         ("target", 0.2))}
    name = data.shard_name(split, start)
    data.save_shard(root / name, {**bits, "n_actions": np.ones(n, np.int32)},
                    np.arange(start, start + n), np.arange(start, start + n))
    return name


def test_the_split_it_writes_holds_the_first_test_shard_and_the_dense_frequency(tmp_path):
    rng = np.random.default_rng(0)
    root = tmp_path / "data" / "pipes"
    root.mkdir(parents=True)
    shards = {"train": [_shard(root, "train", 0, 6, rng), _shard(root, "train", 6, 5, rng)],
              "val": [_shard(root, "val", 0, 3, rng)],
              "test": [_shard(root, "test", 0, 4, rng), _shard(root, "test", 4, 4, rng)]}
    (root / "manifest.json").write_text(json.dumps({"shape": list(SHAPE), "shards": shards,
                                                    "seed": 3}))
    out = tmp_path / "split"
    compare_predictors.write_split(root, out)
    _, targets = data.load_split(root, "train")  # all 11 targets at once
    with np.load(out / "frequency.npz") as z:
        np.testing.assert_allclose(z["frequency"], metrics.frequency_map(targets), atol=1e-7)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["shards"] == {"train": [], "val": [], "test": ["test-00000000.npz"]}
    assert manifest["sizes"]["test"] == 4 and manifest["frequency_from_train"] == 11
    x_all, y_all = data.load_split(root, "test")
    x, y = data.load_split(out, "test")
    np.testing.assert_array_equal(x, x_all[:4])
    np.testing.assert_array_equal(y, y_all[:4])


def test_a_split_without_training_shards_is_refused(tmp_path):
    with pytest.raises(SystemExit, match="no training shards"):
        compare_predictors.write_split(ROOT / "results/predictors/test_split/pipes", tmp_path)


def test_bad_arguments_name_the_argument(tmp_path, capsys):
    ckpt = ROOT / "results/checkpoints"
    with pytest.raises(SystemExit):
        compare_predictors.parse(["--old", str(ckpt), "--new", str(ckpt), "--kinds", "truth"])
    assert "--kinds 'truth': must be among cnn, diffusion" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        compare_predictors.parse(["--old", str(ckpt), "--new", str(tmp_path), "--kinds", "cnn",
                                  "--domains", "pipes"])
    assert f"no checkpoint {tmp_path}/cnn/pipes" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        compare_predictors.parse(["--old", str(ckpt), "--new", str(ckpt), "--limit", "0"])
    assert "--limit 0: must be >= 1" in capsys.readouterr().err


@pytest.mark.slow
def test_the_shipped_cnn_against_itself_gives_its_recorded_gpu_row(tmp_path):
    out = tmp_path / "same.json"
    ckpt = str(ROOT / "results/checkpoints")
    assert compare_predictors.main([
        "--old", ckpt, "--new", ckpt, "--data", str(ROOT / "results/predictors/test_split"),
        "--kinds", "cnn", "--domains", "shelf", "--limit", "128", "--out", str(out)]) == 0
    row = json.loads(out.read_text())["cnn"]["shelf"]
    recorded = json.loads((ROOT / "results/predictors/cnn_shelf.json").read_text())["test"]
    for side in ("old", "new"):
        for key in ("bce", "iou", "brier"):
            assert row[side][key] == pytest.approx(recorded[key], rel=2e-3, abs=1e-4), (side, key)
    assert row["new_beats_old"] is False  # the same model does not beat itself
