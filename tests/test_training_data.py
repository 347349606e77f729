"""The training-data generator: seeds, settings, and (slow) generated samples checked against
the scenes' true occupancy and against the loop's own map rule."""

import dataclasses

import numpy as np
import pytest

from blindjax import training_data as data
from blindjax.errors import ConfigError


def test_scene_seeds_are_disjoint_between_splits_and_reproducible():
    idx = np.arange(1000)
    seeds = [data.scene_seed(5, s, idx) for s in range(3)]
    assert len(set(np.concatenate(seeds).tolist())) == 3000
    np.testing.assert_array_equal(data.scene_seed(5, 1, idx[7:9]), seeds[1][7:9])


def test_settings_are_validated():
    with pytest.raises(ConfigError, match="max_actions"):
        data.DataConfig(min_actions=3, max_actions=2)
    assert "contact_mark" not in {f.name for f in dataclasses.fields(data.DataConfig)}  # the loop's
    with pytest.raises(ConfigError, match="label.*one of interacted, all"):
        data.DataConfig(label="touched")
    assert data.DataConfig().label == data.PAPER_LABEL == "interacted"


@pytest.mark.slow
def test_generated_samples_agree_with_the_true_scenes_and_reproduce():
    """Two pipes samples: observations never contradict the truth, targets are the true
    occupancy of obstacles, and sample i does not depend on its batch position."""
    gen = data.Generator("pipes")
    idx = np.array([3, 4])
    out = gen(data.scene_seed(0, 0, idx), data.action_keys(0, 0, idx))
    scenes = gen.scenes(data.scene_seed(0, 0, idx))
    truth = np.asarray(scenes.crop_unknown(scenes.occupancy))
    assert out["free"].shape == (2, 24, 40, 32)
    assert not (out["free"] & truth).any()          # swept free space is truly free
    assert not (out["target"] & ~truth).any()       # targets are true occupancy
    assert not (out["free"] & out["target"]).any()
    assert ((1 <= out["n_actions"]) & (out["n_actions"] <= 7)).all()
    swapped = gen(data.scene_seed(0, 0, idx[::-1]), data.action_keys(0, 0, idx[::-1]))
    for key in ("free", "contact", "target"):
        np.testing.assert_array_equal(swapped[key][::-1], out[key])


@pytest.mark.slow
def test_the_every_object_label_is_the_rasterized_occupancy_of_every_object():
    """label=all: the same actions and maps as the paper's label, and a target that is the
    world's rasterizer on every object but the known structure (touched or not), a superset of
    the touched objects' target."""
    import jax
    import jax.numpy as jnp

    from blindjax import world as W
    from blindjax.world.scenes.common import ROLE, STRUCTURE

    idx = np.array([3, 4])
    seeds, keys = data.scene_seed(0, 0, idx), data.action_keys(0, 0, idx)
    touched = data.Generator("pipes")(seeds, keys)
    gen = data.Generator("pipes", data.DataConfig(label="all"))
    every = gen(seeds, keys)
    for key in ("free", "contact", "n_actions"):
        np.testing.assert_array_equal(every[key], touched[key])
    assert not (touched["target"] & ~every["target"]).any()
    scenes = gen.scenes(seeds)
    for i in range(len(idx)):
        prims = jax.tree.map(lambda x, i=i: x[i], scenes.primitives)
        objects = jnp.asarray(ROLE[np.asarray(scenes.label[i])] != STRUCTURE)
        want = np.asarray(scenes.crop_unknown(W.rasterize(scenes.grid, prims.replace(
            valid=prims.valid & objects))))
        assert want.any() and want.sum() > touched["target"][i].sum()
        np.testing.assert_array_equal(every["target"][i], want)
