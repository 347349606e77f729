"""The learned link estimator (the paper's third CPF refinement).

A small MLP reads the residual window ending at the stop, (W, 6) external torques, and predicts
the contacted link 1..6; `link_weights` turns its probabilities into the particle filter's
per-link weights, "lightly": w_L = floor + (1 − floor) p_L, so a link the net rules out keeps a
log-weight of log(floor) ≈ −2.3 (floor 0.1), small beside the ℓ gaps between basins (tens to
thousands), and the friction-cone likelihood still decides between near-ties.

Input features, per window: r / σ (σ: the sensor noise per joint, the CPF's residual_std),
divided by s = max(‖(r/σ)_last‖, 1), flattened, with log s; with `use_q`, also sin q and
cos q at the stop. The paper's MLP reads τ_ext alone, and so does the default: q did not help
(held-out accuracy 69.9 % with q, 70.5 % without, on windows ending 0–40 ms after the
detection; CPU, 2026-12-15). What limits it is physics more than the net: a link's force
leaves the joints beyond it untouched (ℓ's bound in `contact.cpf`), but a normal force on a
wrist cylinder passes through that joint's own axis and leaves it untouched too, so link 5
passes for 4 and 6 for 5. With windows ending 0–350 ms after the detection (the shipped
training set, which covers the MJX backend's late, settled windows) it scores 64 % (40 000
contacts, 8000 steps): a window that ends soon after the onset still shows the pre-contact
baseline, i.e. the model-error bias, which the net can subtract; a settled one does not. A
backend window reaching back before the onset would give it that. Held-out accuracy per link:
`results/checkpoints/link_estimator/metrics.json`.

Training data: `contact.synthetic.synthetic_contacts` (a random configuration, a random
surface sample of a link drawn uniformly from 1..6, a held force in its friction cone, the
observer's response with sensor noise and model-error bias; that module's docstring). Synthetic,
not MJX: the MJX backend was being written while this was trained; its contacts can replace
these through the same features.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx

from blindjax import resources
from blindjax.checkpointing import restore_here
from blindjax.contact.synthetic import SyntheticContacts
from blindjax.errors import config_error
from blindjax.robot import params

N_CLASSES = 6  # links 1..6 (the base, link 0, cannot be seen by the joints)
REPO = resources.SOURCE_ROOT
SHIPPED = str(resources.checkpoint_dir() / "link_estimator")
SENSOR_STD = params.TORQUE_NOISE_NM


@dataclasses.dataclass(frozen=True)
class LinkEstimatorConfig:
    """window: residual samples read (W). hidden: widths of the hidden layers. use_q: also
    read sin q, cos q at the stop (module docstring). std: (6,) per-joint scale of the
    residual (Nm)."""

    window: int = 32
    hidden: tuple[int, ...] = (128, 128)
    use_q: bool = False
    std: tuple[float, ...] = SENSOR_STD

    def __post_init__(self):
        if not (isinstance(self.window, int) and self.window >= 1):
            raise config_error("window", self.window, "an int >= 1")
        if not (len(self.hidden) >= 1 and all(isinstance(h, int) and h >= 1 for h in self.hidden)):
            raise config_error("hidden", self.hidden, "one or more ints >= 1")
        object.__setattr__(self, "hidden", tuple(self.hidden))
        if not isinstance(self.use_q, bool):
            raise config_error("use_q", self.use_q, "a bool")
        if not (len(self.std) == 6 and all(s > 0 for s in self.std)):
            raise config_error("std", self.std, "six positive numbers (Nm)")
        object.__setattr__(self, "std", tuple(float(s) for s in self.std))

    @property
    def n_features(self) -> int:
        return 6 * self.window + 1 + (12 if self.use_q else 0)


def features(config: LinkEstimatorConfig, window, q) -> jax.Array:
    """window (..., W, 6) residuals (Nm), q (..., 6) -> (..., n_features) (module docstring)."""
    x = window / jnp.asarray(config.std, window.dtype)
    scale = jnp.maximum(jnp.sqrt(jnp.sum(jnp.square(x[..., -1, :]), axis=-1)), 1.0)
    x = x / scale[..., None, None]
    parts = [jnp.reshape(x, x.shape[:-2] + (-1,)), jnp.log(scale)[..., None]]
    if config.use_q:
        parts += [jnp.sin(q), jnp.cos(q)]
    return jnp.concatenate(parts, axis=-1)


class LinkMLP(nnx.Module):
    """features (..., n_features) -> logits (..., 6) over links 1..6."""

    def __init__(self, config: LinkEstimatorConfig, rngs: nnx.Rngs):
        widths = (config.n_features,) + config.hidden
        self.layers = nnx.List([nnx.Linear(a, b, rngs=rngs) for a, b in zip(widths, widths[1:])])
        self.head = nnx.Linear(widths[-1], N_CLASSES, rngs=rngs)

    def __call__(self, x):
        for layer in self.layers:
            x = nnx.gelu(layer(x))
        return self.head(x)


class LinkEstimator:
    """A trained `LinkMLP` with its settings: `probabilities(window, q)` (..., 6) over links
    1..6, `link_weights(window, q, floor)` (..., 7) for `particle_filter`. Jit-able pure
    functions of arrays (the parameters are closed over)."""

    def __init__(self, model: LinkMLP, config: LinkEstimatorConfig):
        self.model, self.config = model, config
        graphdef, state = nnx.split(model)

        def logits(window, q):
            return nnx.merge(graphdef, state)(features(config, window, q))

        self.logits = logits

    def probabilities(self, window, q) -> jax.Array:
        w = self.config.window
        if window.shape[-2] < w:
            raise ValueError(f"the link estimator reads a residual window of {w} samples, got "
                             f"{window.shape[-2]} (shape {tuple(window.shape)})")
        return jax.nn.softmax(self.logits(window[..., -w:, :], q), axis=-1)

    def link_weights(self, window, q, floor: float) -> jax.Array:
        p = self.probabilities(window, q)
        w = floor + (1.0 - floor) * p
        return jnp.concatenate([jnp.zeros(p.shape[:-1] + (1,), p.dtype), w], axis=-1)


# ---------------------------------------------------------------------------------------------
# Checkpoints (orbax): <dir>/state (the parameters), <dir>/config.json (LinkEstimatorConfig)


def checkpoint_path(path: str | Path | None) -> Path:
    """The checkpoint directory: None or "" = the shipped one; relative = from the repository."""
    path = Path(path or SHIPPED)
    return path if path.is_absolute() else REPO / path


def save(path: str | Path, model: LinkMLP, config: LinkEstimatorConfig, metrics: dict) -> Path:
    """Write the checkpoint (replacing one there) and metrics.json beside it."""
    import shutil

    import orbax.checkpoint as ocp

    path = checkpoint_path(path)
    path.mkdir(parents=True, exist_ok=True)
    if (path / "state").exists():
        shutil.rmtree(path / "state")
    with ocp.StandardCheckpointer() as ckpt:
        ckpt.save(path / "state", nnx.state(model, nnx.Param))
    (path / "config.json").write_text(json.dumps(dataclasses.asdict(config), indent=1) + "\n")
    (path / "metrics.json").write_text(json.dumps(metrics, indent=1) + "\n")
    return path


def load(path: str | Path | None = None) -> LinkEstimator:
    """The estimator saved at `path` (None: the shipped checkpoint). A missing or unreadable
    checkpoint is a ValueError naming the file."""
    path = checkpoint_path(path)
    cfg_file = path / "config.json"
    if not cfg_file.is_file() or not (path / "state").is_dir():
        raise ValueError(f"no link-estimator checkpoint at {path} (needs {cfg_file} and "
                         f"{path / 'state'}/); train one with "
                         "`python -m experiments.train_link_estimator`")
    try:
        config = LinkEstimatorConfig(**json.loads(cfg_file.read_text()))
    except Exception as e:
        raise ValueError(f"link-estimator checkpoint {cfg_file} is unreadable: {e}") from e
    model = nnx.eval_shape(lambda: LinkMLP(config, nnx.Rngs(0)))
    graphdef, abstract = nnx.split(model, nnx.Param)
    try:
        state = restore_here(path / "state", abstract)
    except Exception as e:
        raise ValueError(f"link-estimator checkpoint {path / 'state'} is unreadable or does "
                         f"not match {cfg_file}: {type(e).__name__}: {e}") from e
    return LinkEstimator(nnx.merge(graphdef, state), config)


# ---------------------------------------------------------------------------------------------
# Synthetic contacts


# ---------------------------------------------------------------------------------------------
# Training


def train(data: SyntheticContacts, config: LinkEstimatorConfig, *, steps: int = 3000,
          batch: int = 256, lr: float = 1e-3, seed: int = 0, progress=None) -> LinkMLP:
    """Fit a `LinkMLP` by cross-entropy with optax AdamW (cosine-decayed lr); progress: a
    callable(step, loss) called every 100 steps (e.g. a tqdm update)."""
    import optax

    x = features(config, data.residual[:, -config.window:], data.q)
    y = data.link - 1
    model = LinkMLP(config, nnx.Rngs(seed))
    tx = optax.adamw(optax.cosine_decay_schedule(lr, steps), weight_decay=1e-4)
    opt = nnx.Optimizer(model, tx, wrt=nnx.Param)

    @nnx.jit
    def step(model, opt, xb, yb):
        def loss_fn(model):
            return optax.softmax_cross_entropy_with_integer_labels(model(xb), yb).mean()

        loss, grads = nnx.value_and_grad(loss_fn)(model)
        opt.update(model, grads)
        return loss

    rng = np.random.default_rng(seed)
    n = x.shape[0]
    for i in range(steps):
        pick = jnp.asarray(rng.integers(0, n, batch))
        loss = step(model, opt, x[pick], y[pick])
        if progress is not None and (i + 1) % 100 == 0:
            progress(i + 1, float(loss))
    return model


def accuracy(estimator: LinkEstimator, data: SyntheticContacts) -> dict:
    """Held-out accuracy overall and per true link 1..6, and the mean probability of the truth."""
    p = np.asarray(jax.jit(estimator.probabilities)(data.residual, data.q))
    link = np.asarray(data.link)
    hit = np.argmax(p, axis=-1) + 1 == link
    per_link = {str(k): float(hit[link == k].mean()) for k in range(1, 7) if np.any(link == k)}
    return dict(accuracy=float(hit.mean()), per_link=per_link, n=int(len(link)),
                p_true=float(np.mean(p[np.arange(len(link)), link - 1])))


__all__ = ["LinkEstimator", "LinkEstimatorConfig", "LinkMLP", "SHIPPED", "accuracy",
           "checkpoint_path", "features", "load", "save", "train"]
