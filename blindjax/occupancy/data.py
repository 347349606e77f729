"""How the predictors' training data is stored: bit-packed compressed shards and a manifest.

Samples are made by `blindjax.training_data` (it composes the stages, beside the loop); this
module only reads and writes them, for `experiments.gen_data` and `experiments.train`.
"""

from __future__ import annotations

import numpy as np

SPLITS = ("train", "val", "test")


def to_input(free, contact_map) -> np.ndarray:
    """The partial map (..., X', Y', Z') float32 in {0, 0.5, 1} from its free / contact bits
    (free wins, as in `blindjax.occupancy.partial_map`)."""
    x = np.where(contact_map, 1.0, 0.5)
    return np.where(free, 0.0, x).astype(np.float32)


def pack(bits: np.ndarray) -> np.ndarray:
    """(n, X', Y', Z') bool -> (n, ceil(X'Y'Z' / 8)) uint8."""
    return np.packbits(bits.reshape(bits.shape[0], -1), axis=1)


def unpack(packed: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """The inverse of `pack`: (n, bytes) uint8 -> (n, *shape) bool."""
    size = int(np.prod(shape))
    return np.unpackbits(packed, axis=1, count=size).reshape((-1,) + tuple(shape)).astype(bool)


def shard_name(split: str, start: int) -> str:
    return f"{split}-{start:08d}.npz"


def save_shard(path, samples: dict, seeds: np.ndarray, index: np.ndarray) -> None:
    """One shard: the samples' bit planes (packed, compressed), n_actions, scene seeds, index."""
    tmp = str(path) + ".tmp.npz"
    np.savez_compressed(tmp, free=pack(samples["free"]), contact=pack(samples["contact"]),
                        target=pack(samples["target"]), n_actions=samples["n_actions"],
                        scene_seed=seeds, index=index)
    import os

    os.replace(tmp, path)  # a shard cut off mid-write never looks complete


def load_split(root, split: str):
    """(inputs (n, X', Y', Z') float32 in {0, 0.5, 1}, targets (n, X', Y', Z') float32 in
    {0, 1}) of one split of a data set written by `experiments.gen_data` (its manifest.json
    names the shards). ValueError naming the file when a shard is missing or damaged."""
    import json
    from pathlib import Path

    root = Path(root)
    manifest_path = root / "manifest.json"
    if not manifest_path.is_file():
        raise ValueError(f"no data set at {root}: {manifest_path} is missing "
                         f"(write one with python -m experiments.gen_data)")
    manifest = json.loads(manifest_path.read_text())
    shape = tuple(manifest["shape"])
    xs, ys = [], []
    for name in manifest["shards"][split]:
        path = root / name
        try:
            with np.load(path) as z:
                free, con, tgt = (unpack(z[k], shape) for k in ("free", "contact", "target"))
        except (OSError, ValueError, KeyError) as err:
            raise ValueError(f"data shard {path} is missing or damaged: {err}") from err
        xs.append(to_input(free, con))
        ys.append(tgt.astype(np.float32))
    if not xs:
        raise ValueError(f"data set {root} has no {split!r} shards")
    return np.concatenate(xs), np.concatenate(ys)
