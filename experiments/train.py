"""Train an occupancy predictor on a data set of `experiments.gen_data`, and ship it. A Hydra
app over the same `domain` and `predictor` groups as `experiments.run` (conf/train.yaml):

    python -m experiments.train predictor=cnn domain=pipes [data=data/predictors epochs=40
        init=results/checkpoints/cnn/pipes select=score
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
machine, continues there). `init=CHECKPOINT_DIR` starts a run that has no such state from a
checkpoint's parameters instead of a fresh model (fine-tuning a shipped model on your own
domain, or going on from one whose training state is gone), with a fresh optimizer; the
architecture keys must match the checkpoint's, and the starting parameters are validated
first: they stay the best unless an epoch beats them. An epoch still running at `max_minutes` is
cut there and validated (its `fraction` of the training split is in the history). Early
stopping: `patience` epochs without a better validation score. `select=score_and_iou`: an
epoch is better only if it also keeps the best's validation IoU at 0.5 (for a model meant to
replace another on both metrics; BCE alone can trade IoU away on sparse targets). Validation:
the CNN's BCE (the score), IoU at 0.5 and Brier; the diffusion model's denoising loss at fixed
noise (the score) and the sampler's BCE / IoU / Brier on the first `eval_scenes` validation
scenes with `eval_samples` samples. At the end (or when stopped)
the best parameters go to <out>/<predictor>/<domain>/ (`blindjax.occupancy.checkpoint`), the
test metrics beside the two baselines to <results>/predictors/<predictor>_<domain>.json, and a
figure of test slices to <results>/figures/predictor_<predictor>_<domain>.png and the
training curves to predictor_<predictor>_<domain>_curves.png.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import hydra
import jax
import numpy as np
from omegaconf import DictConfig

from blindjax.occupancy import checkpoint as ckpt
from blindjax.occupancy import data as data_lib
from blindjax.occupancy import metrics as metrics_lib
from blindjax.occupancy.kinds import KINDS
from blindjax.occupancy.learned import DiffusionPredictorConfig
from blindjax.training_data import PAPER_LABEL
from experiments.runner.app import compose, launch, one_line_errors
from experiments.runner.app import value as resolved
from experiments.runner.config import CONFIG_DIR, TRAIN_KEYS, SettingError, domain_config_of
from experiments.runner.training import Trainer

SELECT = ("score", "score_and_iou")  # which epochs become the best (train's docstring)


def settings(cfg: DictConfig) -> dict:
    """Composed config -> the run's settings (plain values). `domain_asked`: the domain's full
    settings when the command line set a preset or knob (checked against the data's), else
    None."""
    run = {}
    for key, _, _ in TRAIN_KEYS:
        value = resolved(cfg, key)
        run[key] = value if value is None or isinstance(value, (str, int, float)) else tuple(value)
    run["predictor"], run["domain"] = str(cfg.predictor.name), str(cfg.domain.name)
    if run["predictor"] not in KINDS:
        raise SettingError("predictor", run["predictor"], f"a trained kind: {', '.join(KINDS)}")
    for key in ("epochs", "batch", "patience", "n_points", "eval_scenes", "eval_samples",
                "test_limit", "test_samples", "steps", "chunk"):
        if run[key] < 1:
            raise SettingError(key, run[key], ">= 1")
    if run["select"] not in SELECT:
        raise SettingError("select", run["select"], " or ".join(SELECT))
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


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)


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
    _save(fig, path)


def curves_figure(path: Path, history: list, n_train: int, title: str) -> None:
    """Training loss and validation score against training samples seen (a cut epoch counts
    its fraction), the best epoch marked: whether training had stopped improving."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    seen = np.cumsum([h["fraction"] * n_train for h in history])
    score = [h["val_score"] for h in history]
    best = int(np.argmin(score))
    fig, ax = plt.subplots(figsize=(5.5, 3.2))
    ax.plot(seen, [h["train_loss"] for h in history], "o-", ms=3, label="training loss")
    ax.plot(seen, score, "s-", ms=3, label="validation score")
    ax.plot(seen[best], score[best], "k*", ms=10, label=f"best (epoch {history[best]['epoch']})")
    ax.set_xlabel("training samples seen")
    ax.set_yscale("log")
    ax.legend(fontsize=7)
    ax.set_title(title, fontsize=9)
    _save(fig, path)


def train(run: dict) -> int:
    t0 = time.perf_counter()
    root = Path(run["data"]) / run["domain"]
    domain_config = data_domain(root, run)
    print(f"domain {run['domain']} settings (the data's manifest): "
          f"{domain_config or 'not recorded by this data set'}", flush=True)
    # the loop's contact-mark rule the maps were folded with (None: data made before it was kept)
    manifest = json.loads((root / "manifest.json").read_text())
    contact_mark = manifest.get("contact_mark")
    # the target's label (data made before it was a choice: the paper's)
    label = (manifest.get("data_config") or {}).get("label", PAPER_LABEL)
    if label != PAPER_LABEL:
        print(f"label {label}: not the paper's ({PAPER_LABEL}); the checkpoint records it and "
              "every job that loads it says so", flush=True)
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
    elif run["init"]:
        trainer.warm_start(run["init"])
        print(f"started from the parameters of {run['init']} (a fresh optimizer)", flush=True)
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
              "domain_config": domain_config, "contact_mark": contact_mark, "label": label,
              "init": prog.get("init"), "init_val": prog.get("init_val"),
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
                                                 "contact_mark": contact_mark,
                                                 "label": label})
    results = Path(run["results"])
    (results / "predictors").mkdir(parents=True, exist_ok=True)
    name = f"{trainer.kind}_{run['domain']}"
    (results / "predictors" / f"{name}.json").write_text(json.dumps(report, indent=1))
    figure(results / "figures" / f"predictor_{name}.png", xs, ys, est,
           f"{name}: test IoU {test['iou']:.3f}, Brier {test['brier']:.4f} "
           f"(frequency baseline IoU {base['frequency']['iou']:.3f})")
    curves_figure(results / "figures" / f"predictor_{name}_curves.png", prog["history"], len(xt),
                  f"{name}: stopped on {stop} after {prog['epoch']} epochs")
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
