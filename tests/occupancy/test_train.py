"""experiments.train end to end on a tiny synthetic data set: epochs, resume, the shipped
checkpoint, the metrics beside the baselines, the figure."""

import json

import numpy as np
import pytest

from blindjax import occupancy
from blindjax.occupancy import data
from blindjax.stages import PREDICTORS
from experiments import train

SHAPE = (24, 40, 32)


def _dataset(root, n=(16, 8, 8)):
    rng = np.random.default_rng(0)
    root.mkdir(parents=True)
    shards = {}
    for split, count in zip(data.SPLITS, n):
        free = np.zeros((count,) + SHAPE, bool)
        free[:, :6] = True
        tgt = np.zeros((count,) + SHAPE, bool)
        ys = rng.integers(8, 30, count)
        for i, y in enumerate(ys):  # a "pipe" along x at a random y, touched near the front
            tgt[i, 6:, y:y + 3, 10:13] = True
        con = np.zeros_like(free)
        con[np.arange(count), 6, ys, 10] = True
        name = data.shard_name(split, 0)
        data.save_shard(root / name, {"free": free, "contact": con, "target": tgt,
                                      "n_actions": np.ones(count, np.int32)},
                        np.arange(count), np.arange(count))
        shards[split] = [name]
    (root / "manifest.json").write_text(json.dumps({"shape": list(SHAPE), "shards": shards}))


@pytest.mark.slow
def test_train_cnn_resumes_and_ships_a_loadable_checkpoint(tmp_path):
    _dataset(tmp_path / "data" / "pipes")
    common = ["predictor=cnn", "domain=pipes", f"data={tmp_path / 'data'}", "batch=8",
              "widths=[2,2,2,2]", "kernels=[3,3,3]", "n_points=1", "lr=0.01",
              f"state={tmp_path / 'state'}", f"out={tmp_path / 'ckpt'}",
              f"results={tmp_path / 'results'}"]
    assert train.main(common + ["epochs=1"]) == 0
    report = json.loads((tmp_path / "results/predictors/cnn_pipes.json").read_text())
    assert report["epochs"] == 1 and len(report["history"]) == 1
    assert train.main(common + ["epochs=2"]) == 0  # resumes at epoch 1
    report = json.loads((tmp_path / "results/predictors/cnn_pipes.json").read_text())
    assert report["epochs"] == 2 and [h["epoch"] for h in report["history"]] == [0, 1]
    assert set(report["baselines"]) == {"partial_map", "frequency"}
    for key in ("bce", "iou", "brier"):
        assert np.isfinite(report["test"][key])
    assert (tmp_path / "results/figures/predictor_cnn_pipes.png").stat().st_size > 1000
    pred = PREDICTORS.make(
        "cnn", "pipes", config=occupancy.CNNConfig(checkpoint=str(tmp_path / "ckpt/cnn/pipes")))
    x, _ = data.load_split(tmp_path / "data" / "pipes", "test")
    est = np.asarray(pred(x[:2], None))
    occupancy.check_prediction("cnn", est, x[:2].shape)
