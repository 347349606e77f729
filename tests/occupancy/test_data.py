"""Training data storage: the bit planes, the shards and their manifest round trip."""

import json

import numpy as np
import pytest

from blindjax.occupancy import data


def test_pack_unpack_round_trip():
    bits = np.random.default_rng(0).uniform(size=(3, 24, 40, 32)) > 0.7
    packed = data.pack(bits)
    assert packed.shape == (3, 24 * 40 * 32 // 8) and packed.dtype == np.uint8
    np.testing.assert_array_equal(data.unpack(packed, (24, 40, 32)), bits)


def test_partial_map_from_bits_lets_free_win():
    free = np.array([True, False, False, True])
    con = np.array([False, True, False, True])
    np.testing.assert_array_equal(data.to_input(free, con), [0.0, 1.0, 0.5, 0.0])


def test_load_split_names_a_damaged_shard(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps(
        {"shape": [2, 2, 2], "shards": {"train": ["train-00000000.npz"]}}))
    (tmp_path / "train-00000000.npz").write_bytes(b"junk")
    with pytest.raises(ValueError, match="train-00000000.npz is missing or damaged"):
        data.load_split(tmp_path, "train")
    with pytest.raises(ValueError, match="manifest.json is missing"):
        data.load_split(tmp_path / "none", "train")


def test_shards_round_trip_through_load_split(tmp_path):
    rng = np.random.default_rng(1)
    shape = (4, 8, 8)
    free = rng.uniform(size=(5,) + shape) > 0.8
    con = ~free & (rng.uniform(size=(5,) + shape) > 0.95)
    tgt = rng.uniform(size=(5,) + shape) > 0.9
    data.save_shard(tmp_path / "test-00000000.npz",
                    {"free": free, "contact": con, "target": tgt,
                     "n_actions": np.ones(5, np.int32)}, np.arange(5), np.arange(5))
    (tmp_path / "manifest.json").write_text(json.dumps(
        {"shape": list(shape), "shards": {"test": ["test-00000000.npz"]}}))
    x, y = data.load_split(tmp_path, "test")
    np.testing.assert_array_equal(x, data.to_input(free, con))
    np.testing.assert_array_equal(y, tgt.astype(np.float32))
