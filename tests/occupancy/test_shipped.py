"""The shipped, GPU-trained predictors on the CPU, against data they did not produce: the
committed test split (results/predictors/test_split/, scenes of split 2, never trained on), its
targets and the training set's per-voxel frequency, and against the metrics the GPU run recorded.
"""

import json
from pathlib import Path

import jax
import numpy as np
import pytest

from blindjax import training_data
from blindjax.occupancy import data as data_lib
from blindjax.occupancy import metrics as metrics_lib
from blindjax.occupancy.learned import DiffusionPredictorConfig
from blindjax.stages import PREDICTORS

RESULTS = Path(__file__).resolve().parents[2] / "results" / "predictors"
N_TEST = 128  # experiments.train's test_limit in the run that made the checkpoints


def _split(domain):
    root = RESULTS / "test_split" / domain
    x, y = data_lib.load_split(root, "test")
    with np.load(root / "frequency.npz") as z:
        frequency = z["frequency"]
    return x[:N_TEST], y[:N_TEST], frequency


def manifest_train_size(domain):
    return json.loads((RESULTS / f"cnn_{domain}.json").read_text())["n_train"]


@pytest.mark.parametrize("domain", ["pipes", "shelf"])
def test_the_test_split_holds_no_training_scene(domain):
    root = RESULTS / "test_split" / domain
    manifest = json.loads((root / "manifest.json").read_text())
    with np.load(root / manifest["shards"]["test"][0]) as z:
        seeds, index = z["scene_seed"], z["index"]
    np.testing.assert_array_equal(seeds, training_data.scene_seed(manifest["seed"], 2, index))
    train = training_data.scene_seed(manifest["seed"], 0, np.arange(manifest_train_size(domain)))
    assert not np.intersect1d(seeds, train).size


@pytest.mark.slow
@pytest.mark.parametrize("domain", ["pipes", "shelf"])
def test_shipped_cnn_beats_both_baselines_on_the_cpu_as_recorded(domain):
    x, y, frequency = _split(domain)
    recorded = json.loads((RESULTS / f"cnn_{domain}.json").read_text())
    pred = PREDICTORS.make("cnn", domain)
    est = np.concatenate([np.asarray(pred(x[i:i + 16], None)) for i in range(0, len(x), 16)])
    got = metrics_lib.metrics(est, y, x)
    base = metrics_lib.baselines(x, y, frequency)
    for name in ("partial_map", "frequency"):
        assert got["bce"] < base[name]["bce"] and got["iou"] > base[name]["iou"], (name, got, base)
    assert got["voxels"] == recorded["test"]["voxels"]
    # the GPU's numbers, from the CPU: the checkpoint loads as it was trained
    for key in ("bce", "iou", "brier"):
        assert got[key] == pytest.approx(recorded["test"][key], rel=2e-3, abs=1e-4), key
        assert base["frequency"][key] == pytest.approx(recorded["baselines"]["frequency"][key])


@pytest.mark.slow
def test_shipped_diffusion_beats_the_frequency_on_a_few_test_scenes():
    x, y, frequency = _split("shelf")
    # the first two scenes with an object left to predict (>= 100 unknown target voxels)
    pick = np.flatnonzero(((x == 0.5) & (y > 0.5)).sum(axis=(1, 2, 3)) >= 100)[:2]
    x, y = x[pick], y[pick]
    # chunk 1: 2 x n_samples grids per network call, what a 24 GB CPU holds at these widths
    pred = PREDICTORS.make("diffusion", "shelf",
                           config=DiffusionPredictorConfig(n_samples=10, chunk=1))
    est = np.asarray(pred(x, jax.random.split(jax.random.key(0), len(x))))
    got = metrics_lib.metrics(est, y, x)
    base = metrics_lib.baselines(x, y, frequency)["frequency"]
    assert got["bce"] < base["bce"] and got["iou"] > base["iou"], (got, base)


@pytest.mark.parametrize("kind", ["cnn", "diffusion"])
@pytest.mark.parametrize("domain", ["pipes", "shelf"])
def test_no_shipped_model_warns_about_scene_settings_at_the_default_preset(kind, domain):
    from blindjax.loop import LoopConfig
    from blindjax.world.scenes import preset
    from experiments.runner.job import trained_elsewhere

    root = RESULTS.parents[1] / "results" / "checkpoints" / kind / domain
    meta = json.loads((root / "model.json").read_text())
    assert meta["metrics"]["domain_config"] is not None  # recorded, so the check means something
    assert trained_elsewhere(meta, preset(domain, "paper"), LoopConfig()) == {}
