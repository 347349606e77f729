"""Training data for the occupancy predictors (`blindjax.training_data` describes a sample).
A Hydra app over the same `domain` group as `experiments.run` (conf/gen_data.yaml):

    python -m experiments.gen_data domain=pipes n=20000 out=data/predictors [val=1000
        test=1000 seed=0 batch=256 shard=1024] [noise_rad=0.25 edges=24 ...]
        [loop.contact_mark=estimate loop.contact_mark_radius_m=0.03]   # the loop's own keys
    python -m experiments.gen_data domain=shelf domain.preset=v1 domain.max_blockers=4
    python -m experiments.gen_data -m domain=pipes,shelf        # one job per domain

Writes (out: the job's run directory unless given; `train` reads data/predictors unless given
data=) <out>/<domain>/manifest.json (with the domain's full settings, which `train` checks)
and bit-packed compressed shards <split>-<start>.npz (3 bits per voxel: free, contact, target;
~0.25 kB a sample compressed, measured on 256 CPU samples of each domain). A shard that
exists is skipped, so a run cut off resumes where it stopped; data of other settings in the
same place is refused. Prints samples/s, overall and after the first jitted call (which
compiles unless the persistent cache has it).
"""

from __future__ import annotations

# No fast-compile flag here (`experiments.runner.compiling`): the generator does not plan, and
# XLA's autotuner pays for itself on its kernels. The same code on one H100 kind: 438-494
# samples/s with the autotuner (2026-12-23, first call 7-20 s), 123-130 without (2026-12-25,
# first call 35-43 s); on the CPU, where the flag does nothing, the code of both days makes the
# same samples, today's 1.4x faster.
import dataclasses
import json
import time
from pathlib import Path

import hydra
import jax
import numpy as np
from omegaconf import DictConfig
from tqdm import tqdm

from blindjax import training_data as samples
from blindjax.loop import LoopConfig
from blindjax.occupancy import data
from experiments.runner.app import compose, launch, one_line_errors, value
from experiments.runner.config import (
    CONFIG_DIR,
    GEN_DATA_KEYS,
    SettingError,
    build_settings,
    domain_config_of,
)


def settings(cfg: DictConfig) -> tuple[dict, samples.DataConfig, object, LoopConfig]:
    """Composed config -> (run settings, DataConfig, the domain's settings dataclass, the loop
    settings whose contact-mark rule the maps follow)."""
    run = {k: cfg[k] for k, _, _ in GEN_DATA_KEYS if k not in ("out", "loop")}
    run["domain"] = str(cfg.domain.name)
    for key in ("n", "batch", "shard"):
        if run[key] < 1:
            raise SettingError(key, run[key], ">= 1")
    if run["seed"] < 0:
        raise SettingError("seed", run["seed"], ">= 0")
    for split in ("val", "test"):
        if run[split] is None:
            run[split] = max(run["batch"], run["n"] // 16)
        elif run[split] < 1:
            raise SettingError(split, run[split], ">= 1 or null (max(batch, n // 16))")
    fields = {f.name for f in dataclasses.fields(samples.DataConfig)}
    config = build_settings(samples.DataConfig, {k: cfg[k] for k in fields}, "")
    loop = build_settings(LoopConfig, cfg.loop, "loop")
    domain_config = domain_config_of(cfg.domain)
    run["out"] = value(cfg, "out")
    return run, config, domain_config, loop


def _check_shard(path: Path, seed: int, split_id: int, start: int, stop: int) -> None:
    """A shard kept from an earlier run must hold exactly samples start..stop of this seed."""
    with np.load(path) as z:
        index, seeds = z["index"], z["scene_seed"]
    want = np.arange(start, stop)
    if not (np.array_equal(index, want)
            and np.array_equal(seeds, samples.scene_seed(seed, split_id, want))):
        raise SystemExit(f"{path} holds samples {index.min()}..{index.max()} of another run "
                         f"(seed or shard size); expected {start}..{stop - 1} of seed {seed}: "
                         f"remove it or pick another out=")


def _check_manifest(root: Path, manifest: dict) -> None:
    """Shards kept from an earlier run must come from the same distribution and seed."""
    path = root / "manifest.json"
    if not path.is_file():
        return
    old = json.loads(path.read_text())
    for key in ("seed", "data_config", "domain_config", "contact_mark"):
        if key in old and old[key] != manifest[key]:
            raise SettingError("out", str(root.parent), "a directory without other data",
                               message=f"{root} holds data with another {key} "
                               f"({old[key]} != {manifest[key]}): remove it or pick another out=")


def generate(run: dict, config: samples.DataConfig, domain_config=None,
             loop: LoopConfig | None = None) -> dict:
    root = Path(run["out"]) / run["domain"]
    gen = samples.Generator(run["domain"], config, domain_config, loop)
    identity = {"seed": run["seed"], "data_config": dataclasses.asdict(config),
                "domain_config": dataclasses.asdict(gen.domain_config),
                "contact_mark": samples.contact_mark_of(gen.loop)}
    _check_manifest(root, identity)
    root.mkdir(parents=True, exist_ok=True)
    sizes = {"train": run["n"], "val": run["val"], "test": run["test"]}
    shards = {s: [] for s in data.SPLITS}
    stats = {"samples": 0, "seconds": 0.0, "contacts": 0, "target_voxels": 0, "touched": 0,
             "touched_marked": 0, "first_call_s": None, "steady_samples": 0, "steady_s": 0.0}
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
                out = gen(samples.scene_seed(run["seed"], split_id, idx),
                          samples.action_keys(run["seed"], split_id, idx))
                dt = time.perf_counter() - t
                keep = min(run["batch"], stop - b0)
                parts.append({k: v[:keep] for k, v in out.items()})
                stats["samples"] += keep
                stats["seconds"] += dt
                if stats["first_call_s"] is None:  # compilation included: not in the rate
                    stats["first_call_s"] = dt
                else:
                    stats["steady_samples"] += keep
                    stats["steady_s"] += dt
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
            data.save_shard(root / name, merged, samples.scene_seed(run["seed"], split_id, idx),
                            idx)
    bar.close()
    manifest = {"domain": run["domain"], "sizes": sizes, "shape": list(gen.shape),
                "offset": list(gen.offset), "shards": shards, **identity,
                "device": str(jax.devices()[0].device_kind)}
    (root / "manifest.json").write_text(json.dumps(manifest, indent=1))
    if stats["samples"]:
        rate = stats["samples"] / stats["seconds"]
        steady = stats["steady_samples"] / stats["steady_s"] if stats["steady_s"] else None
        print(json.dumps({"domain": run["domain"], "samples": stats["samples"],
                          "samples_per_s": round(rate, 2),
                          "samples_per_s_after_first_call":
                              None if steady is None else round(steady, 2),
                          "first_call_s": round(stats["first_call_s"], 2),
                          "batch": run["batch"], "device": manifest["device"],
                          "contact_voxels_per_sample": stats["contacts"] / stats["samples"],
                          "target_voxels_per_sample": stats["target_voxels"] / stats["samples"],
                          "samples_touching_an_object": stats["touched"],
                          "marked_fraction_of_touched":
                              stats["touched_marked"] / max(stats["touched"], 1)}))
    return manifest


def main(argv: list[str]) -> dict:
    """`python -m experiments.gen_data ARGV...` without a Hydra job (tests, notebooks)."""
    return generate(*settings(compose("gen_data", argv)))


@hydra.main(config_path=str(CONFIG_DIR), config_name="gen_data", version_base="1.3")
@one_line_errors
def cli(cfg: DictConfig) -> None:
    generate(*settings(cfg))


if __name__ == "__main__":
    launch(cli, "experiments.gen_data")
