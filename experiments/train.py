"""Train an occupancy predictor on a data set of `experiments.gen_data`, and ship it. A Hydra
app over the same `domain` and `predictor` groups as `experiments.run` (conf/train.yaml):

    python -m experiments.train predictor=cnn domain=pipes [data=data/predictors epochs=40
        batch=32 lr=1e-3 patience=4 widths=[16,32,48,64] kernels=[7,5,3] n_points=4
        entropy_weight=0.01 max_minutes=9 seed=0 state=results/device/train
        out=<run dir>/checkpoints results=<run dir> eval_samples=8 test_limit=256]
    python -m experiments.train -m predictor=cnn,diffusion domain=pipes,shelf
    python -m experiments.train predictor=cnn out=results/checkpoints results=results  # ship

The domain's settings are the data's (its manifest records them; training says which); a
`domain.preset=` or `domain.<knob>=` given here must match them, else training is refused.
Every epoch (one pass over the training split) it validates, keeps the best parameters, and
writes an orbax checkpoint of the whole training state under <state>/<predictor>/<domain>/
(resumed from the last one on the next call: a run cut off after `max_minutes`, or by the
machine, continues there). An epoch still running at `max_minutes` is cut there and validated
(its `fraction` of the training split is in the history). Early stopping: `patience` epochs
without a better validation score. Validation: the CNN's BCE (the score), IoU at 0.5 and
Brier; the diffusion model's denoising loss at fixed noise (the score) and the sampler's BCE /
IoU / Brier on the first
`eval_scenes` validation scenes with `eval_samples` samples. At the end (or when stopped)
the best parameters go to <out>/<predictor>/<domain>/ (`blindjax.occupancy.checkpoint`), the
test metrics beside the two baselines to <results>/predictors/<predictor>_<domain>.json, and a
figure of test slices to <results>/figures/predictor_<predictor>_<domain>.png.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import hydra
import jax
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp
from flax import nnx
from omegaconf import DictConfig
from tqdm import tqdm

from blindjax.occupancy import checkpoint as ckpt
from blindjax.occupancy import data as data_lib
from blindjax.occupancy import metrics as metrics_lib
from blindjax.occupancy.diffusion import sample_estimate
from blindjax.occupancy.kinds import KINDS, get_kind
from blindjax.occupancy.learned import DiffusionPredictorConfig
from blindjax.occupancy.unet import cnn_features
from experiments.runner.app import compose, launch, one_line_errors
from experiments.runner.app import value as resolved
from experiments.runner.config import CONFIG_DIR, TRAIN_KEYS, SettingError, domain_config_of

DEFAULTS = {"predictor": "cnn", "domain": "pipes", "domain_asked": None,
            **{k: tuple(d) if isinstance(d, list) else d for k, _, d in TRAIN_KEYS}}
"""The settings' defaults as plain values (benchmarks build a `Trainer` from them)."""


def settings(cfg: DictConfig) -> dict:
    """Composed config -> the run's settings (plain values). `domain_asked`: the domain's full
    settings when the command line set a preset or knob (checked against the data's), else
    None."""
    run = {}
    for key, _, _ in TRAIN_KEYS:
        value = resolved(cfg, key)
        run[key] = tuple(value) if not isinstance(value, (str, int, float)) else value
    run["predictor"], run["domain"] = str(cfg.predictor.name), str(cfg.domain.name)
    if run["predictor"] not in KINDS:
        raise SettingError("predictor", run["predictor"], f"a trained kind: {', '.join(KINDS)}")
    for key in ("epochs", "batch", "patience", "n_points", "eval_scenes", "eval_samples",
                "test_limit", "test_samples", "steps", "chunk"):
        if run[key] < 1:
            raise SettingError(key, run[key], ">= 1")
    if not run["lr"] > 0 or not run["max_minutes"] > 0:
        key = "lr" if not run["lr"] > 0 else "max_minutes"
        raise SettingError(key, run[key], "> 0")
    asked = any(cfg.domain[k] is not None for k in cfg.domain if k not in ("name", "source"))
    run["domain_asked"] = dataclasses.asdict(domain_config_of(cfg.domain)) if asked else None
    return run


def data_domain(root: Path, run: dict) -> dict | None:
    """The data's domain settings from its manifest, refused where they differ from those
    asked for on the command line."""
    if not (root / "manifest.json").is_file():
        raise SettingError("data", run["data"], "a gen_data output", message=(
            f"config key data={run['data']!r}: no training data for domain={run['domain']} "
            f"({root / 'manifest.json'} is missing): write it with python -m "
            f"experiments.gen_data domain={run['domain']} out={run['data']} (gen_data writes "
            "into its own run directory unless out= is given), or give data=<that out>"))
    manifest = json.loads((root / "manifest.json").read_text())
    recorded, asked = manifest.get("domain_config"), run["domain_asked"]
    if manifest.get("domain", run["domain"]) != run["domain"]:
        raise SettingError("domain", run["domain"], f"the data's domain ({manifest['domain']})",
                           message=f"{root} holds {manifest['domain']} data, not "
                           f"domain={run['domain']}")
    if asked is not None and recorded != asked:
        diff = sorted(k for k in asked if recorded is None or recorded.get(k) != asked[k])
        have = "records no domain settings" if recorded is None else "was made with " + ", ".join(
            f"{k}={recorded.get(k)!r}" for k in diff)
        raise SettingError("domain", run["domain"], "the data's settings", message=(
            f"{root} {have}, not the domain.* asked for ({', '.join(f'{k}={asked[k]!r}' for k in diff)}): "
            "generate data with those settings (python -m experiments.gen_data ...) or drop the "
            "domain.* overrides to train on the data's"))
    return recorded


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
        self.best = nnx.state(self.model, nnx.Param).to_pure_dict()
        self.progress = {"epoch": 0, "best_score": float("inf"), "bad_epochs": 0,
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
        while self.progress["epoch"] < run["epochs"]:
            if self.progress["bad_epochs"] >= run["patience"]:
                return "early_stop"
            if time.perf_counter() > deadline:
                return "time"
            epoch = self.progress["epoch"]
            order = np.random.default_rng((run["seed"], epoch)).permutation(len(xt))
            key = jax.random.fold_in(jax.random.key(run["seed"]), epoch)
            losses, t_steps = [], 0.0
            bar = tqdm(range(n_batches), desc=f"{self.kind}/{run['domain']} epoch {epoch}",
                       unit="batch", leave=False)
            for i in bar:
                if i > 0 and time.perf_counter() > deadline:  # a long epoch: cut it, validate
                    break
                idx = order[i * b:(i + 1) * b]
                x, y = jnp.asarray(xt[idx]), jnp.asarray(yt[idx])
                t = time.perf_counter()
                loss = float(self.train_step(self.model, self.opt, x, y, jax.random.fold_in(key, i)))
                if i > 0 or epoch > 0:  # the first step compiles
                    t_steps += time.perf_counter() - t
                    self.progress["train_samples"] += b
                losses.append(loss)
                bar.set_postfix(loss=f"{loss:.4f}")
            self.progress["train_s"] += t_steps
            val = self.validate(xv, yv)
            better = val["score"] < self.progress["best_score"]
            if better:
                self.progress["best_score"] = val["score"]
                self.best = nnx.state(self.model, nnx.Param).to_pure_dict()
            self.progress["bad_epochs"] = 0 if better else self.progress["bad_epochs"] + 1
            self.progress["history"].append({"epoch": epoch, "train_loss": float(np.mean(losses)),
                                             "fraction": len(losses) / n_batches,
                                             **{f"val_{k}": v for k, v in val.items()}})
            self.progress["epoch"] = epoch + 1
            print(json.dumps(self.progress["history"][-1]), flush=True)
            self.save()
            if self.progress["bad_epochs"] >= run["patience"]:
                return "early_stop"
        return "epochs"


def figure(path: Path, x, y, est, title: str, n: int = 3) -> None:
    """Input / target / prediction slices (z through each sample's target mass) side by side."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = min(n, len(x))
    fig, axes = plt.subplots(n, 3, figsize=(7.5, 2.6 * n), squeeze=False)
    for r in range(n):
        mass = y[r].sum(axis=(0, 1))
        z = int(np.argmax(mass)) if mass.any() else x.shape[-1] // 2
        for c, (img, name) in enumerate(((x[r], "input"), (y[r], "target"),
                                         (est[r], "prediction"))):
            ax = axes[r, c]
            ax.imshow(img[:, :, z].T, origin="lower", vmin=0, vmax=1, cmap="viridis")
            ax.set_title(f"{name} (z={z})" if r == 0 else f"z={z}", fontsize=8)
            ax.set_xticks([])
            ax.set_yticks([])
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


def train(run: dict) -> int:
    t0 = time.perf_counter()
    root = Path(run["data"]) / run["domain"]
    domain_config = data_domain(root, run)
    print(f"domain {run['domain']} settings (the data's manifest): "
          f"{domain_config or 'not recorded by this data set'}", flush=True)
    # the loop's contact-mark rule the maps were folded with (None: data made before it was kept)
    contact_mark = json.loads((root / "manifest.json").read_text()).get("contact_mark")
    xt, yt = data_lib.load_split(root, "train")
    if run["train_limit"]:
        xt, yt = xt[:run["train_limit"]], yt[:run["train_limit"]]
    xv, yv = data_lib.load_split(root, "val")
    xs, ys = data_lib.load_split(root, "test")
    xs, ys = xs[:run["test_limit"]], ys[:run["test_limit"]]
    print(f"data {root}: train {len(xt)}, val {len(xv)}, test {len(xs)}", flush=True)
    trainer = Trainer(run)
    if trainer.restore():
        print(f"resumed at epoch {trainer.progress['epoch']}", flush=True)
    deadline = time.perf_counter() + 60.0 * run["max_minutes"]  # of training, data loaded
    stop = trainer.fit(xt, yt, xv, yv, deadline)
    done = stop != "time"
    best = trainer.best_model()
    n_test = run["test_samples"]
    est = trainer.estimate(best, xs, n_samples=n_test, batch=run["batch"])
    test = metrics_lib.metrics(est, ys, xs)
    base = metrics_lib.baselines(xs, ys, metrics_lib.frequency_map(yt))
    prog = trainer.progress
    report = {"predictor": trainer.kind, "domain": run["domain"], "stopped": stop,
              "finished": done, "epochs": prog["epoch"], "test": test, "baselines": base,
              "beats_baselines": all(test[k] < base[b][k] for b in base for k in ("bce", "brier"))
              and all(test["iou"] > base[b]["iou"] for b in base),
              "train_samples_per_s": prog["train_samples"] / prog["train_s"]
              if prog["train_s"] else None,
              "n_train": len(xt), "n_val": len(xv), "n_test": len(xs),
              "device": jax.devices()[0].device_kind, "jax": jax.__version__,
              "domain_config": domain_config, "contact_mark": contact_mark,
              "settings": {k: list(v) if isinstance(v, tuple) else v for k, v in run.items()},
              "history": prog["history"]}
    if trainer.learned.sampled:
        report["sampler"] = {"n_samples": n_test, "steps": run["steps"],
                             "guidance": run["guidance"]}
        DiffusionPredictorConfig(n_samples=n_test, steps=run["steps"], guidance=run["guidance"])
    out = Path(run["out"]) / trainer.kind / run["domain"]
    ckpt.save_model(out, trainer.kind, trainer.config, best, domain=run["domain"],
                    shape=xs.shape[1:], metrics={"test": test, "baselines": base,
                                                 "epochs": prog["epoch"], "finished": done,
                                                 "domain_config": domain_config,
                                                 "contact_mark": contact_mark})
    results = Path(run["results"])
    (results / "predictors").mkdir(parents=True, exist_ok=True)
    name = f"{trainer.kind}_{run['domain']}"
    (results / "predictors" / f"{name}.json").write_text(json.dumps(report, indent=1))
    figure(results / "figures" / f"predictor_{name}.png", xs, ys, est,
           f"{name}: test IoU {test['iou']:.3f}, Brier {test['brier']:.4f} "
           f"(frequency baseline IoU {base['frequency']['iou']:.3f})")
    print(json.dumps({k: report[k] for k in ("predictor", "domain", "stopped", "epochs", "test",
                                              "baselines", "beats_baselines",
                                              "train_samples_per_s")}), flush=True)
    print(f"wrote {out} in {time.perf_counter() - t0:.0f} s", flush=True)
    return 0


def main(argv: list[str]) -> int:
    """`python -m experiments.train ARGV...` without a Hydra job (tests, notebooks)."""
    return train(settings(compose("train", argv)))


@hydra.main(config_path=str(CONFIG_DIR), config_name="train", version_base="1.3")
@one_line_errors
def cli(cfg: DictConfig) -> None:
    train(settings(cfg))


if __name__ == "__main__":
    launch(cli, "experiments.train")
