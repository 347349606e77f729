"""Predictor timings: CNN per grid at B = 1 and B = 200, the diffusion n-sample estimate at
B = 1 and per scene at B = 200, and training throughput (samples/s) of both models.

    python -m experiments.bench predictors [--domain pipes] [--fresh] [--batches 1,200]
        [--diffusion-batches 1,200] [--n-samples 50] [--steps 10] [--chunk 4]
        [--train-batch 32] [--repeats 5] [--network-autotune-level 4|none] [--out results/bench]

Loads the shipped checkpoints (what the loop runs); --fresh times untrained models of the
training defaults' architecture instead (`experiments.runner.training.model_config`). Each figure is the
median of --repeats timed calls after a compiling one. Writes
results/bench/predictors_<device>.json naming the device.
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from blindjax import occupancy
from blindjax.occupancy import checkpoint as ckpt
from blindjax.occupancy.kinds import KINDS
from blindjax.occupancy.learned import NETWORK_AUTOTUNE_LEVEL
from blindjax.world.scenes import get_domain
from experiments.runner import training as train
from experiments.runner.compiling import CompileLog, autotune_level


def _maps(b: int, shape, seed: int = 0) -> jax.Array:
    """Partial maps like the data's: a free corridor, a few contacts, the rest unknown."""
    rng = np.random.default_rng(seed)
    x = np.full((b,) + tuple(shape), 0.5, np.float32)
    x[:, : shape[0] // 3, shape[1] // 3: 2 * shape[1] // 3] = 0.0
    idx = rng.integers(0, np.array(shape), size=(b * 3, 3))
    x[np.repeat(np.arange(b), 3), idx[:, 0], idx[:, 1], idx[:, 2]] = 1.0
    return jnp.asarray(x)


def _time(fn, repeats: int) -> float:
    jax.block_until_ready(fn())
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def _fresh_checkpoints(root: Path, domain: str, shape) -> dict:
    paths = {}
    for kind in KINDS:
        cfg = train.model_config(dict(train.DEFAULTS, predictor=kind))
        paths[kind] = root / kind
        ckpt.save_model(paths[kind], kind, cfg, ckpt.build(kind, cfg), domain=domain, shape=shape)
    return paths


def train_throughput(kind: str, shape, batch: int, repeats: int) -> float:
    run = dict(train.DEFAULTS, predictor=kind, batch=batch)
    with tempfile.TemporaryDirectory() as tmp:
        run["state"] = tmp
        trainer = train.Trainer(run)
        x = _maps(batch, shape)
        y = (x == 1.0).astype(jnp.float32)
        key = jax.random.key(0)
        dt = _time(lambda: trainer.train_step(trainer.model, trainer.opt, x, y, key), repeats)
    return batch / dt


def _measure(args, shape, record: dict) -> None:
    """Fill record's cnn, diffusion and train_samples_per_s timings."""
    with tempfile.TemporaryDirectory() as tmp:
        paths = (_fresh_checkpoints(Path(tmp), args.domain, shape) if args.fresh else
                 {k: ckpt.shipped_path(k, args.domain) for k in KINDS})
        level = args.network_autotune_level
        cnn = occupancy.CNNPredictor(args.domain, occupancy.CNNConfig(checkpoint=str(paths["cnn"]),
                                                                      autotune_level=level))
        for b in (int(v) for v in args.batches.split(",") if v):
            x, keys = _maps(b, shape), jax.random.split(jax.random.key(0), b)
            dt = _time(lambda x=x, keys=keys: cnn(x, keys), args.repeats)
            record["cnn"][f"B={b}"] = {"call_ms": 1e3 * dt, "per_grid_ms": 1e3 * dt / b}
            print(json.dumps({"cnn": b, **record["cnn"][f"B={b}"]}), flush=True)
        cfg = occupancy.DiffusionPredictorConfig(checkpoint=str(paths["diffusion"]),
                                                 n_samples=args.n_samples, steps=args.steps,
                                                 guidance=args.guidance, chunk=args.chunk,
                                                 autotune_level=level)
        diff = occupancy.DiffusionPredictor(args.domain, cfg)
        for b in (int(v) for v in args.diffusion_batches.split(",") if v):
            x, keys = _maps(b, shape), jax.random.split(jax.random.key(0), b)
            dt = _time(lambda x=x, keys=keys: diff(x, keys), max(1, args.repeats // 2))
            record["diffusion"][f"B={b}"] = {"call_ms": 1e3 * dt, "per_scene_ms": 1e3 * dt / b}
            print(json.dumps({"diffusion": b, **record["diffusion"][f"B={b}"]}), flush=True)
    for kind in KINDS:
        record["train_samples_per_s"][kind] = train_throughput(kind, shape, args.train_batch,
                                                               args.repeats)
        print(json.dumps({"train": kind, "samples_per_s": record["train_samples_per_s"][kind]}),
              flush=True)


def add_arguments(ap):
    ap.add_argument("--domain", default="pipes")
    ap.add_argument("--fresh", action="store_true")
    ap.add_argument("--batches", default="1,200")
    ap.add_argument("--diffusion-batches", default="1,200")
    ap.add_argument("--n-samples", type=int, default=50)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--guidance", type=float, default=2.0)
    ap.add_argument("--chunk", type=int, default=4)
    ap.add_argument("--train-batch", type=int, default=32)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--network-autotune-level", type=_level, default=NETWORK_AUTOTUNE_LEVEL,
                    help="the predictors' compile level (occupancy.learned; 'none': XLA_FLAGS "
                         "decides); training steps follow XLA_FLAGS")
    ap.add_argument("--out", default=str(ckpt.REPO_ROOT / "results" / "bench"))


def _level(text: str) -> int | None:
    return None if text.lower() == "none" else int(text)


def run(args) -> int:
    shape = tuple(get_domain(args.domain).cabinet.unknown_shape)
    device = jax.devices()[0].device_kind
    record = {"device": device, "platform": jax.devices()[0].platform, "jax": jax.__version__,
              "domain": args.domain, "grid": list(shape), "fresh_models": args.fresh,
              "n_samples": args.n_samples, "steps": args.steps, "guidance": args.guidance,
              "chunk": args.chunk, "xla_gpu_autotune_level": autotune_level(),
              "network_autotune_level": args.network_autotune_level,
              "cnn": {}, "diffusion": {}, "train_samples_per_s": {}}
    with CompileLog() as log:
        _measure(args, shape, record)
    compiles = log.summary()
    record["compile"] = {k: compiles[k] for k in ("compile_s", "n_compiles", "wall_s")}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = "".join(c if c.isalnum() else "_" for c in device).strip("_").lower()
    path = out / f"predictors_{name}.json"
    path.write_text(json.dumps(record, indent=1))
    print(f"wrote {path}")
    return 0

