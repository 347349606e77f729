"""Training data for the occupancy predictors (`blindjax.occupancy.data` describes a sample).

    python -m experiments.gen_data domain=pipes n=20000 [val=1000 test=1000 seed=0 batch=256
        shard=1024 out=data/predictors] [noise_rad=0.25 edges=24 contact_mark=estimate ...]

Writes <out>/<domain>/manifest.json and bit-packed compressed shards <split>-<start>.npz
(3 bits per voxel: free, contact, target; ~0.25 kB a sample compressed, measured on 256
CPU samples of each domain). A shard that
exists is skipped, so a run cut off resumes where it stopped. Prints samples/s.
"""

from __future__ import annotations

import dataclasses
import json
import sys
import time
from pathlib import Path

import jax
import numpy as np
from tqdm import tqdm

from blindjax.occupancy import data

RUN_KEYS = {"domain": str, "n": int, "val": int, "test": int, "seed": int, "batch": int,
            "shard": int, "out": str}


def parse(argv: list[str]) -> tuple[dict, data.DataConfig]:
    """key=value arguments -> (run settings, DataConfig); unknown keys are an error."""
    run = {"domain": "pipes", "n": 1024, "val": None, "test": None, "seed": 0, "batch": 64,
           "shard": 1024, "out": "data/predictors"}  # /data/ is git-ignored
    fields = {f.name: f.type for f in dataclasses.fields(data.DataConfig)}
    cfg = {}
    for arg in argv:
        key, sep, value = arg.partition("=")
        if not sep:
            raise SystemExit(f"arguments are key=value, got {arg!r}")
        if key in RUN_KEYS:
            run[key] = RUN_KEYS[key](value)
        elif key in fields:
            kind = {"int": int, "float": float, "str": str}[str(fields[key])]
            cfg[key] = kind(value)
        else:
            raise SystemExit(f"unknown key {key!r}; known: {', '.join([*RUN_KEYS, *fields])}")
    for split in ("val", "test"):
        if run[split] is None:
            run[split] = max(run["batch"], run["n"] // 16)
    return run, data.DataConfig(**cfg)


def _check_shard(path: Path, seed: int, split_id: int, start: int, stop: int) -> None:
    """A shard kept from an earlier run must hold exactly samples start..stop of this seed."""
    with np.load(path) as z:
        index, seeds = z["index"], z["scene_seed"]
    want = np.arange(start, stop)
    if not (np.array_equal(index, want)
            and np.array_equal(seeds, data.scene_seed(seed, split_id, want))):
        raise SystemExit(f"{path} holds samples {index.min()}..{index.max()} of another run "
                         f"(seed or shard size); expected {start}..{stop - 1} of seed {seed}: "
                         f"remove it or pick another out=")


def generate(run: dict, config: data.DataConfig) -> dict:
    root = Path(run["out"]) / run["domain"]
    root.mkdir(parents=True, exist_ok=True)
    gen = data.Generator(run["domain"], config)
    sizes = {"train": run["n"], "val": run["val"], "test": run["test"]}
    shards = {s: [] for s in data.SPLITS}
    stats = {"samples": 0, "seconds": 0.0, "contacts": 0, "target_voxels": 0, "touched": 0,
             "touched_marked": 0}
    bar = tqdm(total=sum(sizes.values()), desc=f"gen_data {run['domain']}", unit="sample")
    for split_id, split in enumerate(data.SPLITS):
        n = sizes[split]
        for start in range(0, n, run["shard"]):
            name = data.shard_name(split, start)
            shards[split].append(name)
            stop = min(n, start + run["shard"])
            if (root / name).is_file():
                _check_shard(root / name, run["seed"], split_id, start, stop)
                bar.update(stop - start)
                continue
            parts = []
            for b0 in range(start, stop, run["batch"]):
                idx = np.arange(b0, b0 + run["batch"])  # full batches: one compilation
                t = time.perf_counter()
                out = gen(data.scene_seed(run["seed"], split_id, idx),
                          data.action_keys(run["seed"], split_id, idx))
                dt = time.perf_counter() - t
                keep = min(run["batch"], stop - b0)
                parts.append({k: v[:keep] for k, v in out.items()})
                stats["samples"] += keep
                stats["seconds"] += dt
                stats["contacts"] += int(out["contact"][:keep].sum())
                stats["target_voxels"] += int(out["target"][:keep].sum())
                touched = out["target"][:keep].reshape(keep, -1).any(1)
                marked = out["contact"][:keep].reshape(keep, -1).any(1)
                stats["touched"] += int(touched.sum())
                stats["touched_marked"] += int((touched & marked).sum())
                bar.update(keep)
                bar.set_postfix(samples_s=f"{stats['samples'] / stats['seconds']:.1f}")
            merged = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
            idx = np.arange(start, stop)
            data.save_shard(root / name, merged, data.scene_seed(run["seed"], split_id, idx), idx)
    bar.close()
    manifest = {"domain": run["domain"], "seed": run["seed"], "sizes": sizes,
                "shape": list(gen.shape), "offset": list(gen.offset), "shards": shards,
                "data_config": dataclasses.asdict(config),
                "device": str(jax.devices()[0].device_kind)}
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
    if stats["samples"]:
        rate = stats["samples"] / stats["seconds"]
        print(json.dumps({"domain": run["domain"], "samples": stats["samples"],
                          "samples_per_s": round(rate, 2), "device": manifest["device"],
                          "contact_voxels_per_sample": stats["contacts"] / stats["samples"],
                          "target_voxels_per_sample": stats["target_voxels"] / stats["samples"],
                          "samples_touching_an_object": stats["touched"],
                          "marked_fraction_of_touched":
                              stats["touched_marked"] / max(stats["touched"], 1)}))
    return manifest


def main(argv=None) -> int:
    run, config = parse(sys.argv[1:] if argv is None else argv)
    generate(run, config)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
