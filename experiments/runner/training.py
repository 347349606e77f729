"""Training of the occupancy predictors: the model, optimizer, jitted steps and resumable
training state of one run (`Trainer`), shared by `experiments.train` (the entry point) and
`python -m experiments.bench predictors` (training throughput)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp
from flax import nnx
from tqdm import tqdm

from blindjax.occupancy import checkpoint as ckpt
from blindjax.occupancy import metrics as metrics_lib
from blindjax.occupancy.diffusion import sample_estimate
from blindjax.occupancy.kinds import get_kind
from blindjax.occupancy.unet import cnn_features
from experiments.runner.config import TRAIN_KEYS, SettingError

DEFAULTS = {"predictor": "cnn", "domain": "pipes", "domain_asked": None,
            **{k: tuple(d) if isinstance(d, list) else d for k, _, d in TRAIN_KEYS}}
"""The settings' defaults as plain values (benchmarks build a `Trainer` from them)."""



def model_config(run: dict):
    return get_kind(run["predictor"]).train_config(
        widths=run["widths"], kernels=run["kernels"], n_points=run["n_points"],
        cond_dropout=run["cond_dropout"])


class Trainer:
    """The model, optimizer, jitted steps and the resumable training state of one run."""

    def __init__(self, run: dict):
        self.run, self.kind = run, run["predictor"]
        self.learned = learned = get_kind(self.kind)
        self.config = model_config(run)
        self.model = ckpt.build(self.kind, self.config, run["seed"])
        tx = optax.chain(optax.clip_by_global_norm(1.0), optax.adamw(run["lr"]))
        self.opt = nnx.Optimizer(self.model, tx, wrt=nnx.Param)
        ew = run["entropy_weight"]

        def loss_fn(model, x, y, key):
            return learned.loss(model, x, y, key, ew)

        @nnx.jit
        def train_step(model, opt, x, y, key):
            loss, grads = nnx.value_and_grad(loss_fn)(model, x, y, key)
            opt.update(model, grads)
            return loss

        @nnx.jit
        def eval_loss(model, x, y, key):
            return loss_fn(model, x, y, key)

        @nnx.jit
        def cnn_predict(model, x):
            return jax.nn.sigmoid(model(cnn_features(x)))

        self.train_step, self.eval_loss, self.cnn_predict = train_step, eval_loss, cnn_predict
        self._samplers = {}
        self._stepped = False
        self.best = nnx.state(self.model, nnx.Param).to_pure_dict()
        self.progress = {"epoch": 0, "best_score": float("inf"), "best_iou": -1.0, "bad_epochs": 0,
                         "train_s": 0.0, "train_samples": 0, "history": []}
        state_dir = Path(run["state"]).resolve() / self.kind / run["domain"]
        self.manager = ocp.CheckpointManager(
            state_dir, options=ocp.CheckpointManagerOptions(max_to_keep=1, create=True))

    # -- resumable state ------------------------------------------------------------------
    def _tree(self):
        return {"model": nnx.state(self.model, nnx.Param).to_pure_dict(),
                "opt": nnx.state(self.opt, nnx.OptState).to_pure_dict(), "best": self.best}

    def save(self) -> None:
        epoch = self.progress["epoch"]
        self.manager.save(epoch, args=ocp.args.Composite(
            tree=ocp.args.StandardSave(self._tree()),
            progress=ocp.args.JsonSave(self.progress)))
        self.manager.wait_until_finished()

    def restore(self) -> bool:
        step = self.manager.latest_step()
        if step is None:
            return False
        got = self.manager.restore(step, args=ocp.args.Composite(
            tree=ocp.args.StandardRestore(self._tree()), progress=ocp.args.JsonRestore()))
        for part, target in (("model", nnx.state(self.model, nnx.Param)),
                             ("opt", nnx.state(self.opt, nnx.OptState))):
            nnx.replace_by_pure_dict(target, got["tree"][part])
            nnx.update(self.model if part == "model" else self.opt, target)
        self.best = got["tree"]["best"]
        self.progress = dict(got["progress"])
        return True

    def warm_start(self, path) -> None:
        """The model's (and best) parameters from checkpoint directory `path`, the optimizer
        fresh; SettingError naming the keys where the checkpoint's architecture differs."""
        model, meta = ckpt.load_model(path, self.kind)
        theirs = meta["config"]
        ours = json.loads(json.dumps(ckpt.config_to_json(self.kind, self.config)))  # as stored
        differ = sorted(k for k in ours if ours[k] != theirs.get(k))
        if differ:
            have = ", ".join(f"{k}={theirs.get(k)!r}" for k in differ)
            want = ", ".join(f"{k}={ours[k]!r}" for k in differ)
            raise SettingError("init", str(path), "a checkpoint of this run's architecture",
                               message=f"config key init={str(path)!r}: the checkpoint has "
                               f"{have}, this run {want}: give the checkpoint's values or "
                               "drop init")
        params = nnx.state(model, nnx.Param)
        nnx.update(self.model, params)
        self.best = params.to_pure_dict()
        self.progress["init"] = str(path)

    def best_model(self):
        model = ckpt.build(self.kind, self.config)
        state = nnx.state(model, nnx.Param)
        nnx.replace_by_pure_dict(state, self.best)
        nnx.update(model, state)
        return model

    # -- estimates ------------------------------------------------------------------------
    def estimate(self, model, x: np.ndarray, *, n_samples: int, batch: int) -> np.ndarray:
        """Estimates (n, X, Y, Z) of partial maps x with the known voxels re-imposed."""
        out = []
        if not self.learned.sampled:
            for i in range(0, len(x), batch):
                out.append(np.asarray(self.cnn_predict(model, jnp.asarray(x[i:i + batch]))))
            est = np.concatenate(out)
            return np.where(x == 0.0, 0.0, np.where(x == 1.0, 1.0, est))
        graphdef, state = nnx.split(model)
        run = self.run
        chunk = run["chunk"]
        if n_samples not in self._samplers:  # one compilation per sample count

            @jax.jit
            def predict(state, xb, keys):
                return sample_estimate(nnx.merge(graphdef, state), xb, keys,
                                       n_samples=n_samples, steps=run["steps"],
                                       guidance=run["guidance"], chunk=chunk)

            self._samplers[n_samples] = predict
        predict = self._samplers[n_samples]

        keys = jax.random.split(jax.random.key(run["seed"] + 99), len(x))
        for i in range(0, len(x), chunk):
            xb = x[i:i + chunk]
            pad = chunk - len(xb)
            xb_full = np.concatenate([xb, np.repeat(xb[-1:], pad, 0)]) if pad else xb
            kb = keys[i:i + chunk]
            kb = jnp.concatenate([kb, jnp.repeat(kb[-1:], pad, 0)]) if pad else kb
            out.append(np.asarray(predict(state, jnp.asarray(xb_full), kb))[:len(xb)])
        return np.concatenate(out)

    # -- epochs ---------------------------------------------------------------------------
    def validate(self, xv, yv) -> dict:
        run = self.run
        n = min(len(xv), run["eval_scenes"]) if self.learned.sampled else len(xv)
        est = self.estimate(self.model, xv[:n], n_samples=run["eval_samples"],
                            batch=run["batch"])
        m = metrics_lib.metrics(est, yv[:n], xv[:n])
        if not self.learned.sampled:
            m["score"] = m["bce"]
        else:  # the denoising loss at fixed t and noise: cheap, and what training lowers
            key = jax.random.key(run["seed"] + 7)
            losses = [float(self.eval_loss(self.model, jnp.asarray(xv[i:i + run["batch"]]),
                                           jnp.asarray(yv[i:i + run["batch"]]),
                                           jax.random.fold_in(key, i)))
                      for i in range(0, len(xv) - run["batch"] + 1, run["batch"])]
            m["denoise_loss"] = float(np.mean(losses)) if losses else float("nan")
            m["score"] = m["denoise_loss"]
        return m

    def fit(self, xt, yt, xv, yv, deadline: float) -> str:
        run = self.run
        b = run["batch"]
        n_batches = len(xt) // b
        if n_batches < 1:
            raise SystemExit(f"the training split has {len(xt)} samples, fewer than batch={b}")
        if self.progress.get("init") and "init_val" not in self.progress:
            # the starting parameters are the bar: a warm start never ends worse on validation
            val = self.validate(xv, yv)
            self.progress.update(init_val=val, best_score=val["score"], best_iou=val["iou"])
            print(json.dumps({"init_val": val}), flush=True)
        while self.progress["epoch"] < run["epochs"]:
            if self.progress["bad_epochs"] >= run["patience"]:
                return "early_stop"
            if time.perf_counter() > deadline and self.progress["history"]:
                return "time"  # a run validates at least one epoch (cut to a step if need be)
            epoch = self.progress["epoch"]
            order = np.random.default_rng((run["seed"], epoch)).permutation(len(xt))
            key = jax.random.fold_in(jax.random.key(run["seed"]), epoch)
            losses, t_steps, timed = [], 0.0, 0
            bar = tqdm(range(n_batches), desc=f"{self.kind}/{run['domain']} epoch {epoch}",
                       unit="batch", leave=False)
            for i in bar:
                if i > 0 and time.perf_counter() > deadline:  # a long epoch: cut it, validate
                    break
                t = time.perf_counter()  # a step's wall time, the batch's gather and copy in
                idx = order[i * b:(i + 1) * b]
                x, y = jnp.asarray(xt[idx]), jnp.asarray(yt[idx])
                loss = float(self.train_step(self.model, self.opt, x, y, jax.random.fold_in(key, i)))
                if self._stepped:  # a process's first step compiles (a resumed one's too)
                    t_steps += time.perf_counter() - t
                    timed += b
                self._stepped = True
                losses.append(loss)
                bar.set_postfix(loss=f"{loss:.4f}")
            self.progress["train_s"] += t_steps
            self.progress["train_samples"] += timed
            val = self.validate(xv, yv)
            better = val["score"] < self.progress["best_score"] and (
                run["select"] == "score" or val["iou"] >= self.progress.get("best_iou", -1.0))
            if better:
                self.progress["best_score"], self.progress["best_iou"] = val["score"], val["iou"]
                self.best = nnx.state(self.model, nnx.Param).to_pure_dict()
            self.progress["bad_epochs"] = 0 if better else self.progress["bad_epochs"] + 1
            # this epoch's timed steps: the rate each epoch got (alone or beside other runs)
            self.progress["history"].append({"epoch": epoch, "train_loss": float(np.mean(losses)),
                                             "fraction": len(losses) / n_batches,
                                             "train_s": t_steps, "train_samples": timed,
                                             **{f"val_{k}": v for k, v in val.items()}})
            self.progress["epoch"] = epoch + 1
            print(json.dumps(self.progress["history"][-1]), flush=True)
            self.save()
            if self.progress["bad_epochs"] >= run["patience"]:
                return "early_stop"
        return "epochs"
