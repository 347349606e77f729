"""The learned link estimator (the paper's third CPF refinement) and its synthetic contacts.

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

Training data (`synthetic_contacts`): a random configuration, a random surface sample of a
link drawn uniformly from 1..6, a force of 10–60 N in its friction cone, rising linearly
over 0–30 ms and then held, τ_ext = Jᵀf; each joint's residual follows the momentum
observer's discrete response r_{k+1} = r_k + K dt (τ_ext + ε_k + b − r_k) with its gains
(`ObserverConfig`), white sensor noise ε (0.5 Nm on J1–J3, 0.13 Nm on J4–J6) and a constant
model-error bias b ~ N(0, (m/3)²), m = [3.2, 3.9, 1.7, 0.6, 0.4, 0.3] Nm the largest |r|
the observer measured in free motion under the MJX backend's default model error. Contacts
the observer would not detect within 0.3 s are dropped; the window ends 0–350 ms after the
detection: early, during the rise (a stop that reacts at once), to late, settled (the MJX
backend's window ends its 0.3 s stop after the detection, `MjxConfig.stop_s`). The arm is
held at q during the window (at the planner's cautious speed it moves < 0.02 rad in 64 ms). Synthetic, not MJX: the MJX backend was being
written while this was trained; its contacts can replace these through the same features.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from flax import nnx, struct

import blindjax.robot as robot_lib
from blindjax import resources
from blindjax.contact.nnls import cone_rays
from blindjax.errors import config_error
from blindjax.robot import params
from blindjax.robot.observer import ObserverConfig

N_CLASSES = 6  # links 1..6 (the base, link 0, cannot be seen by the joints)
REPO = resources.SOURCE_ROOT
SHIPPED = str(resources.checkpoint_dir() / "link_estimator")
SENSOR_STD = params.TORQUE_NOISE_NM
FREE_MOTION_RESIDUAL = (3.2, 3.9, 1.7, 0.6, 0.4, 0.3)  # observer.py, max |r| under model error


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
    import orbax.checkpoint as ocp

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
        with ocp.StandardCheckpointer() as ckpt:
            state = ckpt.restore(path / "state", abstract)
    except Exception as e:
        raise ValueError(f"link-estimator checkpoint {path / 'state'} is unreadable or does "
                         f"not match {cfg_file}: {type(e).__name__}: {e}") from e
    return LinkEstimator(nnx.merge(graphdef, state), config)


# ---------------------------------------------------------------------------------------------
# Synthetic contacts


@dataclasses.dataclass(frozen=True)
class SyntheticConfig:
    """Synthetic contacts (module docstring). window: samples per residual window. force_n:
    (low, high) force magnitude (N). rise_s: (low, high) force rise time. reaction_s: (low,
    high) time from detection to the window's end. mu: friction coefficient of the cone the
    force is drawn in. model_error: scale of the bias b (0 = none, 1 = the default).
    sensor_std: (6,) white torque noise (Nm). speed: joint-space speed (rad/s) of q̇.
    max_s: contacts not detected this long after the onset are dropped."""

    window: int = 32
    force_n: tuple[float, float] = (10.0, 60.0)
    rise_s: tuple[float, float] = (0.0, 0.03)
    reaction_s: tuple[float, float] = (0.0, 0.35)
    mu: float = 0.4
    model_error: float = 1.0
    sensor_std: tuple[float, ...] = SENSOR_STD
    speed: float = 0.3
    max_s: float = 0.3

    def __post_init__(self):
        if not (isinstance(self.window, int) and self.window >= 1):
            raise config_error("window", self.window, "an int >= 1")
        for name in ("force_n", "rise_s", "reaction_s"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise config_error(name, getattr(self, name), "(low, high) with 0 <= low <= high")
        if not self.model_error >= 0 or not self.mu >= 0 or not self.speed > 0:
            raise config_error("model_error/mu/speed", (self.model_error, self.mu, self.speed),
                               ">= 0, >= 0, > 0")


@struct.dataclass(frozen=True)
class SyntheticContacts:
    """N contacts: q, qd (N, 6) at the stop; residual (N, W, 6) the observer's window; link
    (N,) int32 1..6; sample (N,) int32 surface-sample index; point, normal (N, 3) world;
    force (N, 3) the held force on the robot (N, world); since_onset (N,) seconds from the
    onset to the window's last sample."""

    q: jax.Array
    qd: jax.Array
    residual: jax.Array
    link: jax.Array
    sample: jax.Array
    point: jax.Array
    normal: jax.Array
    force: jax.Array
    since_onset: jax.Array


def link_of_sample(robot, sample) -> np.ndarray:
    return np.asarray(robot.surface_link)[sample]


def _rigid(robot, q, sample, rng, config):
    """Per contact: points, normals (N, 3), τ_ext direction per newton (N, 6), q̇ (N, 6)."""
    n = q.shape[0]
    frames = np.asarray(jax.jit(robot_lib.link_frames)(robot, q))[np.arange(n), link_of_sample(
        robot, sample)]  # (N, 4, 4) the contacted link's frame
    point = np.einsum("nij,nj->ni", frames[:, :3, :3],
                      np.asarray(robot.surface_local)[sample]) + frames[:, :3, 3]
    normal = np.einsum("nij,nj->ni", frames[:, :3, :3], np.asarray(robot.surface_normal)[sample])
    jac = np.asarray(jax.vmap(robot_lib.point_jacobian, in_axes=(None, 0, 0, 0))(
        robot, q, robot.surface_link[sample], robot.surface_local[sample]))[:, :3]  # (N, 3, 6)
    # A unit force in the friction cone: a random convex combination of the pyramid's rays.
    rays = np.asarray(cone_rays(jnp.asarray(normal), config.mu, 4))  # (N, 4, 3)
    mix = rng.dirichlet(np.ones(4), n)
    direction = np.einsum("nk,nkc->nc", mix, rays)
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    torque = np.einsum("nij,ni->nj", jac, direction)
    # q̇ such that the contact point moves into the obstacle (⟨n, ẋ⟩ > 0).
    qd = rng.normal(size=(n, 6))
    qd *= config.speed / np.linalg.norm(qd, axis=-1, keepdims=True)
    qd *= np.sign(np.einsum("nc,nc->n", normal, np.einsum("nij,nj->ni", jac, qd)))[:, None]
    return point, normal, direction, torque, qd


def synthetic_contacts(robot: robot_lib.Robot, n: int, seed: int,
                       config: SyntheticConfig | None = None,
                       observer: ObserverConfig | None = None) -> SyntheticContacts:
    """n detected synthetic contacts (module docstring), deterministic in seed; config None =
    `SyntheticConfig()`, observer None = `ObserverConfig()` (its gains, dt and thresholds)."""
    config = SyntheticConfig() if config is None else config
    observer = ObserverConfig() if observer is None else observer
    rng = np.random.default_rng(seed)
    link_of = np.asarray(robot.surface_link)
    by_link = [np.flatnonzero(link_of == k) for k in range(1, 7)]
    dt, gain = observer.dt, np.asarray(observer.gain)
    thr = np.asarray(observer.threshold)
    steps = int(round(config.max_s / dt))
    extra = np.asarray(config.reaction_s) / dt
    kept, total = [], 0
    while total < n:
        m = min(2 * (n - total) + 16, 4096)  # (m, ~360, 6) float64 per round: <= 70 MB
        q = rng.uniform(np.asarray(robot.q_min), np.asarray(robot.q_max), (m, 6))
        link = rng.integers(1, 7, m)
        sample = np.array([rng.choice(by_link[k - 1]) for k in link])
        point, normal, direction, torque, qd = _rigid(robot, q.astype(np.float32), sample, rng, config)
        force = rng.uniform(*config.force_n, m)
        rise = rng.uniform(*config.rise_s, m)
        bias = config.model_error * rng.normal(size=(m, 6)) * np.asarray(FREE_MOTION_RESIDUAL) / 3
        end_extra = np.round(rng.uniform(*extra, m)).astype(int)
        horizon = steps + int(np.ceil(extra[1])) + 1
        lead = config.window  # samples of residual before the onset (noise and bias only)
        t = (np.arange(horizon + lead) - lead) * dt
        # sample k holds the force over [t_k, t_k + dt): full from t = 0 when rise = 0
        ramp = np.clip((t[None, :] + dt) / np.maximum(rise[:, None], dt), 0.0, 1.0) \
            * (t[None, :] >= 0)
        tau = force[:, None, None] * ramp[..., None] * torque[:, None, :]  # (m, T, 6)
        tau += bias[:, None, :]
        tau += rng.normal(size=tau.shape) * np.asarray(config.sensor_std)
        # The observer's response, starting settled on the bias (it ran long before the onset).
        r = np.empty_like(tau)
        state = bias.copy()
        for k in range(tau.shape[1]):
            r[:, k] = state
            state = state + gain * dt * (tau[:, k] - state)
        fired = np.abs(r[:, lead:lead + steps]) > thr
        detected = fired.any(axis=(1, 2))
        first = lead + np.argmax(fired.any(axis=2), axis=1)
        end = first + end_extra  # the window's last sample
        ok = np.flatnonzero(detected)
        windows = np.stack([r[i, end[i] - config.window + 1:end[i] + 1] for i in ok]) \
            if len(ok) else np.zeros((0, config.window, 6))
        kept.append((q[ok], qd[ok], windows, link[ok], sample[ok], point[ok], normal[ok],
                     force[ok, None] * direction[ok], (end[ok] - lead) * dt))
        total += len(ok)
    parts = [np.concatenate(x)[:n] for x in zip(*kept)]
    q, qd, windows, link, sample, point, normal, force, since = parts
    f32 = np.float32
    return SyntheticContacts(q=jnp.asarray(q, f32), qd=jnp.asarray(qd, f32),
                             residual=jnp.asarray(windows, f32),
                             link=jnp.asarray(link, jnp.int32), sample=jnp.asarray(sample, jnp.int32),
                             point=jnp.asarray(point, f32), normal=jnp.asarray(normal, f32),
                             force=jnp.asarray(force, f32), since_onset=jnp.asarray(since, f32))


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


__all__ = ["LinkEstimator", "LinkEstimatorConfig", "LinkMLP", "SHIPPED", "SyntheticConfig",
           "SyntheticContacts", "accuracy", "checkpoint_path", "features", "load", "save",
           "synthetic_contacts", "train"]
