"""`predictor=cnn|diffusion` from checkpoints: round trip, the loop's protocol, the known-region
guarantee, and clear errors for missing, corrupt or mismatched checkpoints."""

import dataclasses
import json
import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from blindjax import occupancy
from blindjax.errors import ConfigError
from blindjax.occupancy import checkpoint as ckpt
from blindjax.occupancy.diffusion import DiffusionConfig
from blindjax.occupancy.unet import UNetConfig, cnn_features
from blindjax.stages import PREDICTORS

SHAPE = (24, 40, 32)
CNN = UNetConfig(widths=(2, 2, 2, 2), kernels=(3, 3, 3), n_points=1)
DIFF = DiffusionConfig(unet=UNetConfig(in_channels=4, widths=(2, 2, 2, 2), kernels=(3, 3, 3),
                                       n_points=1, temb_dim=2))


@pytest.fixture(scope="module")
def cnn_dir(tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "cnn"
    model = ckpt.build("cnn", CNN, seed=3)
    ckpt.save_model(path, "cnn", CNN, model, domain="pipes", shape=SHAPE)
    return path, model


def _maps(b=2):
    x = np.full((b,) + SHAPE, 0.5, np.float32)
    x[:, :4] = 0.0
    x[:, 10, 10, 10] = 1.0
    return jnp.asarray(x)


def test_cnn_checkpoint_round_trip_gives_the_same_predictions(cnn_dir):
    path, model = cnn_dir
    loaded, meta = ckpt.load_model(path, "cnn", "pipes", SHAPE)
    assert meta["domain"] == "pipes" and meta["kind"] == "cnn"
    x = cnn_features(_maps(1)[:, :8, :8, :8])
    np.testing.assert_allclose(np.asarray(loaded(x)), np.asarray(model(x)), atol=1e-6)


def test_cnn_predictor_follows_the_protocol_and_keeps_known_voxels(cnn_dir):
    path, _ = cnn_dir
    pred = PREDICTORS.make("cnn", "pipes", config=occupancy.CNNConfig(checkpoint=str(path)))
    assert pred.name == "cnn" and pred.informative
    x = _maps()
    est = np.asarray(pred(x, jax.random.split(jax.random.key(0), 2)))
    occupancy.check_prediction("cnn", est, x.shape)
    xn = np.asarray(x)
    np.testing.assert_array_equal(est[xn == 0.0], 0.0)
    np.testing.assert_array_equal(est[xn == 1.0], 1.0)
    with pytest.raises(ValueError, match="takes partial maps"):
        pred(x[:, :8], None)


@pytest.mark.slow
def test_diffusion_predictor_is_keyed_and_keeps_known_voxels(tmp_path):
    path = tmp_path / "diffusion"
    ckpt.save_model(path, "diffusion", DIFF, ckpt.build("diffusion", DIFF), domain="shelf",
                    shape=SHAPE)
    cfg = occupancy.DiffusionPredictorConfig(checkpoint=str(path), n_samples=2, steps=2)
    pred = PREDICTORS.make("diffusion", "shelf", config=cfg)
    x = _maps()
    keys = jax.random.split(jax.random.key(0), 2)
    a, b = np.asarray(pred(x, keys)), np.asarray(pred(x, keys))
    np.testing.assert_array_equal(a, b)
    xn = np.asarray(x)
    np.testing.assert_array_equal(a[xn == 0.0], 0.0)
    np.testing.assert_array_equal(a[xn == 1.0], 1.0)
    assert 0.0 <= a.min() and a.max() <= 1.0
    # the CPU samples one scene at a time unless told otherwise (four abort a 24 GB machine)
    assert jax.default_backend() != "cpu" or pred.chunk == 1
    wide = PREDICTORS.make("diffusion", "shelf", config=dataclasses.replace(cfg, chunk=2))
    assert wide.chunk == 2
    np.testing.assert_allclose(np.asarray(wide(x, keys)), a, atol=1e-5)


def test_weights_digest_follows_the_parameters_not_their_timestamps(tmp_path, cnn_dir):
    path, _ = cnn_dir
    digest = ckpt.weights_digest(path)
    copy = tmp_path / "copy"
    shutil.copytree(path, copy)
    # orbax's timestamps and the training metrics change when the same weights are re-stored
    # or re-scored: the digest must not
    (copy / "params" / "_CHECKPOINT_METADATA").write_text('{"init_timestamp_nsecs": 1}')
    meta = json.loads((copy / "model.json").read_text())
    (copy / "model.json").write_text(json.dumps(meta | {"metrics": {"test": {"bce": 0.1}}}))
    assert ckpt.weights_digest(copy) == digest and len(digest) == 64
    other = tmp_path / "other"
    ckpt.save_model(other, "cnn", CNN, ckpt.build("cnn", CNN, seed=4), domain="pipes",
                    shape=SHAPE)
    assert ckpt.weights_digest(other) != digest
    shutil.rmtree(copy / "params")
    (copy / "params").mkdir()
    with pytest.raises(ckpt.CheckpointError, match=r"copy/params holds no parameters"):
        ckpt.weights_digest(copy)
    with pytest.raises(ckpt.CheckpointError, match=r"model.json is missing"):
        ckpt.weights_digest(tmp_path / "nowhere")


def test_missing_checkpoint_names_the_file(tmp_path):
    with pytest.raises(ckpt.CheckpointError, match=r"nowhere/model.json is missing"):
        PREDICTORS.make("cnn", "pipes",
                                 config=occupancy.CNNConfig(checkpoint=str(tmp_path / "nowhere")))


def test_corrupt_description_names_the_file(tmp_path, cnn_dir):
    import shutil

    path = tmp_path / "bad"
    shutil.copytree(cnn_dir[0], path)
    (path / "model.json").write_text("{not json")
    with pytest.raises(ckpt.CheckpointError, match=r"bad/model.json is corrupt"):
        ckpt.load_model(path, "cnn")


def test_corrupt_parameters_name_the_directory(tmp_path, cnn_dir):
    import shutil

    path = tmp_path / "broken"
    shutil.copytree(cnn_dir[0], path)
    shutil.rmtree(path / "params")
    (path / "params").mkdir()
    (path / "params" / "garbage").write_bytes(b"\x00\x01")
    with pytest.raises(ckpt.CheckpointError, match=r"broken/params is missing or corrupt"):
        ckpt.load_model(path, "cnn")


def test_shape_mismatched_parameters_name_the_parameter(tmp_path, cnn_dir):
    import shutil

    path = tmp_path / "wide"
    shutil.copytree(cnn_dir[0], path)
    meta = json.loads((path / "model.json").read_text())
    meta["config"]["widths"] = [3, 2, 2, 2]  # the description no longer fits the parameters
    (path / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ckpt.CheckpointError, match=r"wide/params: parameter .* has shape"):
        ckpt.load_model(path, "cnn")


def test_wrong_kind_domain_or_grid_is_refused(cnn_dir):
    path, _ = cnn_dir
    with pytest.raises(ckpt.CheckpointError, match="holds a 'cnn' model"):
        ckpt.load_model(path, "diffusion")
    with pytest.raises(ckpt.CheckpointError, match="trained on domain 'pipes', not 'shelf'"):
        ckpt.load_model(path, "cnn", "shelf")
    with pytest.raises(ckpt.CheckpointError, match="is for grids"):
        ckpt.load_model(path, "cnn", "pipes", (8, 8, 8))


def test_diffusion_settings_are_validated():
    with pytest.raises(ConfigError, match="guidance"):
        occupancy.DiffusionPredictorConfig(guidance=0.5)
    with pytest.raises(ConfigError, match="n_samples"):
        occupancy.DiffusionPredictorConfig(n_samples=0)
    with pytest.raises(ConfigError, match="chunk"):
        occupancy.DiffusionPredictorConfig(chunk=0)


def test_default_checkpoint_is_the_shipped_one_of_the_domain():
    assert ckpt.shipped_path("cnn", "shelf").parts[-3:] == ("checkpoints", "cnn", "shelf")


@pytest.mark.parametrize("config", [occupancy.CNNConfig, occupancy.DiffusionPredictorConfig])
@pytest.mark.parametrize("level", [-1, 5, 2.0, "4"])
def test_network_autotune_level_is_validated(config, level):
    with pytest.raises(ConfigError, match="autotune_level"):
        config(autotune_level=level)


def test_network_autotune_level_leaves_cpu_estimates_unchanged(cnn_dir):
    """The level is a GPU compile option; a CPU estimate is the same with it or without."""
    path, _ = cnn_dir
    x = _maps()
    est = {level: np.asarray(occupancy.CNNPredictor(
        "pipes", occupancy.CNNConfig(checkpoint=str(path), autotune_level=level))(x, None))
        for level in (4, 0, None)}
    np.testing.assert_array_equal(est[4], est[None])
    np.testing.assert_array_equal(est[0], est[None])
