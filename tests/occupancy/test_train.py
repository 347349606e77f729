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


def _trainer(tmp_path, *extra):
    from experiments.runner.app import compose
    from experiments.runner.training import Trainer

    _dataset(tmp_path / "data" / "pipes")
    run = train.settings(compose("train", [
        "predictor=cnn", "domain=pipes", f"data={tmp_path / 'data'}", "batch=8",
        "widths=[2,2,2,2]", "kernels=[3,3,3]", "n_points=1", f"state={tmp_path / 'state'}",
        f"out={tmp_path / 'o'}", f"results={tmp_path / 'r'}", *extra]))
    root = tmp_path / "data" / "pipes"
    return Trainer(run), data.load_split(root, "train"), data.load_split(root, "val")


@pytest.mark.slow
@pytest.mark.parametrize("select, best_score", [("score", 0.4), ("score_and_iou", 0.5)])
def test_select_keeps_an_epoch_only_where_it_is_better_on_what_is_asked(tmp_path, monkeypatch,
                                                                      select, best_score):
    import time

    trainer, (xt, yt), (xv, yv) = _trainer(tmp_path, "epochs=2", f"select={select}")
    scripted = iter([{"score": 0.5, "iou": 0.2}, {"score": 0.4, "iou": 0.1}])  # BCE down, IoU down
    monkeypatch.setattr(trainer, "validate", lambda *_: next(scripted))
    assert trainer.fit(xt, yt, xv, yv, time.perf_counter() + 600) == "epochs"
    assert trainer.progress["best_score"] == best_score
    assert trainer.progress["bad_epochs"] == (0 if select == "score" else 1)


@pytest.mark.slow
def test_a_warm_start_keeps_its_parameters_unless_an_epoch_validates_better(tmp_path):
    import jax

    _dataset(tmp_path / "data" / "pipes")
    assert train.main(["predictor=cnn", "domain=pipes", f"data={tmp_path / 'data'}", "batch=8",
                       "widths=[2,2,2,2]", "kernels=[3,3,3]", "n_points=1", "epochs=1",
                       "lr=0.01", f"state={tmp_path / 's1'}", f"out={tmp_path / 'first'}",
                       f"results={tmp_path / 'r1'}"]) == 0
    first = _params(tmp_path / "first/cnn/pipes")
    # a learning rate this large wrecks every epoch: the starting parameters must come out
    assert train.main(["predictor=cnn", "domain=pipes", f"data={tmp_path / 'data'}", "batch=8",
                       "widths=[2,2,2,2]", "kernels=[3,3,3]", "n_points=1", "epochs=2",
                       "lr=50", f"state={tmp_path / 's2'}", f"init={tmp_path / 'first/cnn/pipes'}",
                       f"out={tmp_path / 'second'}", f"results={tmp_path / 'r2'}"]) == 0
    report = json.loads((tmp_path / "r2/predictors/cnn_pipes.json").read_text())
    assert all(h["val_score"] > report["init_val"]["score"] for h in report["history"])
    same = jax.tree.map(lambda a, b: bool(np.array_equal(a, b)), first,
                        _params(tmp_path / "second/cnn/pipes"))
    assert all(jax.tree.leaves(same))
