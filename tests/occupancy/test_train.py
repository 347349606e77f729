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
    # each process's first step compiles and is left out of the rate, the resumed one's too:
    # 2 steps of 8 an epoch, 1 timed
    history = report["history"]
    assert [h["train_samples"] for h in history] == [8, 8]
    assert all(h["train_s"] > 0 for h in history)
    assert report["train_samples_per_s"] == pytest.approx(16 / sum(h["train_s"] for h in history))
    assert set(report["baselines"]) == {"partial_map", "frequency"}
    for key in ("bce", "iou", "brier"):
        assert np.isfinite(report["test"][key])
    assert (tmp_path / "results/figures/predictor_cnn_pipes.png").stat().st_size > 1000
    assert (tmp_path / "results/figures/predictor_cnn_pipes_curves.png").stat().st_size > 1000
    pred = PREDICTORS.make(
        "cnn", "pipes", config=occupancy.CNNConfig(checkpoint=str(tmp_path / "ckpt/cnn/pipes")))
    x, _ = data.load_split(tmp_path / "data" / "pipes", "test")
    est = np.asarray(pred(x[:2], None))
    occupancy.check_prediction("cnn", est, x[:2].shape)


def _params(path):
    from flax import nnx

    from blindjax.occupancy import checkpoint

    model, _ = checkpoint.load_model(path, "cnn")
    return nnx.state(model, nnx.Param).to_pure_dict()


@pytest.mark.slow
def test_init_starts_from_a_checkpoints_parameters_and_refuses_another_architecture(tmp_path):
    import jax

    from experiments.runner.config import SettingError

    _dataset(tmp_path / "data" / "pipes")
    common = ["predictor=cnn", "domain=pipes", f"data={tmp_path / 'data'}", "batch=8",
              "kernels=[3,3,3]", "n_points=1", "epochs=1", f"results={tmp_path / 'results'}"]
    small = ["widths=[2,2,2,2]"]
    assert train.main(common + small + ["lr=0.01", f"state={tmp_path / 's1'}",
                                        f"out={tmp_path / 'first'}"]) == 0
    first = _params(tmp_path / "first/cnn/pipes")
    # a step this small leaves the parameters where init put them: the first run's, not a
    # fresh model's (the same seed, so a fresh start would land back on its initial values)
    assert train.main(common + small + ["lr=1e-12", f"state={tmp_path / 's2'}",
                                        f"init={tmp_path / 'first/cnn/pipes'}",
                                        f"out={tmp_path / 'second'}"]) == 0
    second = _params(tmp_path / "second/cnn/pipes")
    assert train.main(common + small + ["lr=1e-12", f"state={tmp_path / 's3'}",
                                        f"out={tmp_path / 'fresh'}"]) == 0
    fresh = _params(tmp_path / "fresh/cnn/pipes")
    close = jax.tree.map(lambda a, b: bool(np.allclose(a, b, atol=1e-6)), first, second)
    assert all(jax.tree.leaves(close))
    moved = jax.tree.map(lambda a, b: float(np.abs(a - b).max()), first, fresh)
    assert max(jax.tree.leaves(moved)) > 1e-3
    report = json.loads((tmp_path / "results/predictors/cnn_pipes.json").read_text())
    assert report["init"] is None  # the fresh run wrote last
    with pytest.raises(SettingError, match=r"widths=\[2, 2, 2, 2\].*widths=\[4, 4, 4, 4\]"):
        train.main(common + ["widths=[4,4,4,4]", f"state={tmp_path / 's4'}",
                             f"init={tmp_path / 'first/cnn/pipes'}", f"out={tmp_path / 'x'}"])
