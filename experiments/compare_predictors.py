"""Two sets of checkpoints on the same test scenes, through the predictors the loop loads
(`blindjax.stages.PREDICTORS`), so that a retrained model is judged against the one it would
replace by the same code, sampler keys and scenes:

    python -m experiments.compare_predictors --old DIR --new DIR [--data data/predictors
        --kinds cnn,diffusion --domains pipes,shelf --limit 128 --samples 50 --steps 10
        --batch 16 --out results/predictors/same_split.json --split-out DIR]

DIR holds <kind>/<domain>/ checkpoints (as results/checkpoints/). Writes, per kind and domain,
both models' BCE, IoU at 0.5 and Brier over the unknown voxels of the first `--limit` scenes
of the data's test split, and `new_beats_old` (lower BCE and higher IoU). `--split-out`:
also the committable test split per domain (as results/predictors/test_split/<domain>/): the
first test shard, a manifest naming it alone, and frequency.npz, the frequency baseline's
per-voxel map from all the training targets.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

import jax
import numpy as np
from tqdm import tqdm

from blindjax.occupancy import data as data_lib
from blindjax.occupancy import metrics as metrics_lib
from blindjax.occupancy.kinds import KINDS
from blindjax.occupancy.learned import CNNConfig, DiffusionPredictorConfig
from blindjax.stages import PREDICTORS


def estimates(kind: str, domain: str, checkpoint: Path, x: np.ndarray, args) -> np.ndarray:
    if kind == "cnn":
        config = CNNConfig(checkpoint=str(checkpoint))
    else:
        config = DiffusionPredictorConfig(checkpoint=str(checkpoint), n_samples=args.samples,
                                          steps=args.steps)
    pred = PREDICTORS.make(kind, domain, config=config)
    keys = jax.random.split(jax.random.key(args.seed), len(x))  # the same for both models
    out = [np.asarray(pred(x[i:i + args.batch], keys[i:i + args.batch]))
           for i in tqdm(range(0, len(x), args.batch), desc=f"{kind}/{domain} {checkpoint}",
                         unit="batch", leave=False)]
    return np.concatenate(out)


def write_split(root: Path, out: Path) -> None:
    """The first test shard of data set `root`, a manifest naming it alone and the training
    targets' per-voxel frequency (summed shard by shard: the whole split need not fit)."""
    manifest = json.loads((root / "manifest.json").read_text())
    shape, first = tuple(manifest["shape"]), manifest["shards"]["test"][0]
    total, n = np.zeros(shape, np.float64), 0
    for name in manifest["shards"]["train"]:
        with np.load(root / name) as z:
            target = data_lib.unpack(z["target"], shape)
        total += target.sum(axis=0)
        n += len(target)
    if n == 0:
        raise SystemExit(f"{root}: no training shards to take the frequency map from")
    out.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(root / first, out / first)
    with np.load(root / first) as z:
        n_test = len(z["index"])
    np.savez_compressed(out / "frequency.npz", frequency=(total / n).astype(np.float32))
    manifest.update(sizes={"train": 0, "val": 0, "test": n_test},
                    shards={"train": [], "val": [], "test": [first]}, frequency_from_train=n)
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))


def parse(argv):
    ap = argparse.ArgumentParser(prog="python -m experiments.compare_predictors",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", type=Path, required=True)
    ap.add_argument("--new", type=Path, required=True)
    ap.add_argument("--data", type=Path, default=Path("data/predictors"))
    ap.add_argument("--kinds", default="cnn,diffusion")
    ap.add_argument("--domains", default="pipes,shelf")
    ap.add_argument("--limit", type=int, default=128)
    ap.add_argument("--samples", type=int, default=50)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=Path("results/predictors/same_split.json"))
    ap.add_argument("--split-out", type=Path, default=None)
    args = ap.parse_args(argv)
    args.kinds, args.domains = args.kinds.split(","), args.domains.split(",")
    bad = [k for k in args.kinds if k not in KINDS]
    if bad:
        ap.error(f"--kinds {bad[0]!r}: must be among {', '.join(KINDS)}")
    for name in ("limit", "samples", "steps", "batch"):
        if getattr(args, name) < 1:
            ap.error(f"--{name} {getattr(args, name)}: must be >= 1")
    for kind in args.kinds:
        for domain in args.domains:
            for side in ("old", "new"):
                path = getattr(args, side) / kind / domain
                if not (path / "model.json").is_file():
                    ap.error(f"--{side} {getattr(args, side)}: no checkpoint {path}")
    return args


def main(argv=None) -> int:
    args = parse(sys.argv[1:] if argv is None else argv)
    report = {"what": f"old and new checkpoints on the first {args.limit} test scenes of "
                      f"{args.data}, the same code and sampler keys",
              "device": jax.devices()[0].device_kind, "jax": jax.__version__,
              "settings": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()}}
    for domain in args.domains:
        root = args.data / domain
        if not (root / "manifest.json").is_file():
            raise SystemExit(f"--data {args.data}: no data set for {domain} ({root}/manifest.json "
                             "is missing; python -m experiments.gen_data writes one)")
        if args.split_out is not None:
            write_split(root, args.split_out / domain)
        x, y = data_lib.load_split(root, "test")
        x, y = x[:args.limit], y[:args.limit]
        for kind in args.kinds:
            row = {}
            for side in ("old", "new"):
                t0 = time.perf_counter()
                est = estimates(kind, domain, getattr(args, side) / kind / domain, x, args)
                row[side] = {**metrics_lib.metrics(est, y, x),
                             "seconds": round(time.perf_counter() - t0, 1)}
            row["new_beats_old"] = (row["new"]["bce"] < row["old"]["bce"]
                                    and row["new"]["iou"] > row["old"]["iou"])
            report.setdefault(kind, {})[domain] = row
            print(json.dumps({"kind": kind, "domain": domain, **row}), flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(report, indent=1))
    print(f"wrote {args.out}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
