"""Training data for the occupancy predictors (paper, "Training Data for Occupancy Predictor").

One sample: a random scene, 1–7 random actions executed with the geometric backend and the
oracle localizer (the loop's own stages), folded into a partial map by the loop's own rule
(`occupancy.partial_map.update_map`, with the loop's contact-mark settings: `Generator`'s `loop`),
and the target: the occupancy of the objects the robot touched, every other voxel free (the
paper restricts supervision to the interacted objects; `DataConfig.label="all"`, every object
of the scene touched or not, is a departure from the paper, for the question whether a model of
the objects not yet touched helps more: on the CPU ceiling scenes the `predictor=truth` bound of
every object cuts CHS's iterations 3.64x / 2.22x on pipes / shelves, that of the touched objects
1.13x / 1.30x, at beta 1: `results/tables/ceiling_cpu/`). It composes stages, as the loop does,
so it sits beside the loop; how samples are stored is `blindjax.occupancy.data`.

A "random action" is a straight joint-space motion, in `edges` equal edges, from where the
robot stands to a waypoint drawn around the scene's collision-free witness path (the path the
scene generator proves solvable): the witness configuration at a uniform fraction u of its
length, u ~ U(progress_min, 1), plus N(0, noise_rad²) per joint, clipped to the joint limits.
Why so: the loop's plans all enter through the cabinet's opening and reach towards the target,
so the partial maps the predictor meets sweep that corridor; waypoints around the witness give
the same kind of sweeps, and the noise makes them meet the obstacles beside it (the generator
keeps the obstacles `clearance` away from the witness). Uniform random configurations would
mostly hit the cabinet's frame or sweep outside the unknown region and observe nothing there.
A contact stops the motion and retracts the robot to the stopped edge's start (the backend's
semantics); the next action starts there.

Sample i of split s is reproducible from (seed, s, i): its scene seed is
`scene_seed(seed, s, i)` (disjoint between splits) and its action key
`fold_in(fold_in(key(seed), s), i)`.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

import blindjax.robot as robot_lib
from blindjax.contact.oracle import OracleLocalizer
from blindjax.errors import config_error
from blindjax.loop import LoopConfig
from blindjax.occupancy.partial_map import partial_map, update_map
from blindjax.occupancy.truth import TRUTH_MODES
from blindjax.sim.geometric import GeometricBackend, GeometricWorld
from blindjax.world import crop, signed_distance
from blindjax.world.scenes import ROLE, get_domain, sample_seeds
from blindjax.world.scenes.common import STRUCTURE

LABELS = TRUTH_MODES  # a model of either label is bounded by `predictor=truth` of that mode
PAPER_LABEL = "interacted"
_SPLIT_STRIDE = 1 << 30  # scene seeds of split s lie in [s * 2^30, (s + 1) * 2^30)


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """How a sample's actions are drawn (the module docstring gives the reasons), and its target.

    min_actions, max_actions: actions per sample, uniform (paper: 1–7).
    edges: edges per action (equal joint-space steps). noise_rad: std of the waypoint's
    joint noise. progress_min: the waypoint's witness fraction u ~ U(progress_min, 1).
    label: the target, `interacted` (the objects touched: the paper's) or `all` (every object
    but the known structure, touched or not: not the paper's).
    How a contact is marked is the loop's setting (`LoopConfig.contact_mark`), not this one's.
    """

    min_actions: int = 1
    max_actions: int = 7
    edges: int = 24
    noise_rad: float = 0.25
    progress_min: float = 0.3
    label: str = PAPER_LABEL

    def __post_init__(self):
        if self.min_actions < 1:
            raise config_error("min_actions", self.min_actions, ">= 1")
        if self.max_actions < self.min_actions:
            raise config_error("max_actions", self.max_actions,
                               f">= min_actions ({self.min_actions})")
        if self.edges < 1:
            raise config_error("edges", self.edges, ">= 1")
        if not (self.noise_rad >= 0 and np.isfinite(self.noise_rad)):
            raise config_error("noise_rad", self.noise_rad, "finite and >= 0")
        if not 0 <= self.progress_min <= 1:
            raise config_error("progress_min", self.progress_min, "in [0, 1]")
        if self.label not in LABELS:
            raise config_error("label", self.label, f"one of {', '.join(LABELS)}")


def contact_mark_of(loop: LoopConfig) -> dict:
    """The loop's contact-mark settings as a data set's manifest records them."""
    return {"contact_mark": loop.contact_mark, "contact_mark_radius_m": loop.contact_mark_radius_m}


def scene_seed(seed: int, split: int, index: np.ndarray) -> np.ndarray:
    """(n,) uint32 scene seeds of samples `index` of split `split` (0 train, 1 val, 2 test)."""
    index = np.asarray(index, np.int64)
    if (index < 0).any() or (index >= _SPLIT_STRIDE).any():
        raise ValueError(f"sample indices must lie in [0, 2^30), got {index.min()}..{index.max()}")
    return (split * _SPLIT_STRIDE + (int(seed) * 1_000_003 + index) % _SPLIT_STRIDE
            ).astype(np.uint32)


def action_keys(seed: int, split: int, index) -> jax.Array:
    """(n,) PRNG keys of the samples' actions."""
    base = jax.random.fold_in(jax.random.key(seed), split)
    return jax.vmap(lambda i: jax.random.fold_in(base, i))(jnp.asarray(index, jnp.uint32))


def witness_at(witness: jax.Array, u: jax.Array) -> jax.Array:
    """The piecewise-linear witness path (M, 6) at fraction u in [0, 1] of its vertex count."""
    m = witness.shape[0]
    s = u * (m - 1)
    i = jnp.clip(jnp.floor(s).astype(jnp.int32), 0, m - 2)
    t = s - i
    return (1.0 - t) * witness[i] + t * witness[i + 1]


class Generator:
    """Builds the jitted sample function of one domain: scenes -> (free, contact, target).

    free, contact, target: (B, X', Y', Z') bool over the unknown region; the partial map is
    `partial_map(free, contact, ...)` cropped, i.e. 0 free, 1 contact, 0.5 elsewhere.
    """

    def __init__(self, domain: str, config: DataConfig = DataConfig(), domain_config=None,
                 loop: LoopConfig | None = None):
        """loop: the loop settings whose contact-mark rule the partial maps follow (None: the
        defaults)."""
        self.domain, self.config, self.loop = domain, config, loop or LoopConfig()
        self.dom = get_domain(domain)
        self.domain_config = self.dom.config_of(domain_config)
        self.grid = self.dom.grid()
        self.robot = robot_lib.ur10e()
        cab = self.dom.cabinet
        self.offset, self.shape = tuple(cab.unknown_offset), tuple(cab.unknown_shape)
        self.executor = GeometricBackend(self.grid, self.robot)
        self.localizer = OracleLocalizer(self.grid, self.robot)
        self._run = jax.jit(self._run_batch)

    def scenes(self, seeds: np.ndarray):
        return sample_seeds(self.domain, seeds, self.domain_config)

    def _crop(self, w):
        return crop(w, self.offset, self.shape)

    def _action_path(self, key, q, witness):
        """(edges + 1, 6) straight path from q to a random waypoint around the witness."""
        cfg, robot = self.config, self.robot
        ku, kn = jax.random.split(key)
        u = jax.random.uniform(ku, (), minval=cfg.progress_min, maxval=1.0)
        goal = witness_at(witness, u) + cfg.noise_rad * jax.random.normal(kn, (6,))
        goal = jnp.clip(goal, robot.q_min, robot.q_max)
        t = jnp.linspace(0.0, 1.0, cfg.edges + 1)[:, None]
        return (1.0 - t) * q + t * goal

    def _fold(self, free, contact_map, ex, est, unknown):
        """One scene's map after one execution: the loop's rule (`update_map`)."""
        return update_map(self.grid, self.robot, self.loop.contact_mark,
                          self.loop.contact_mark_radius_m, free, contact_map, ex, est, unknown)[:2]

    def _run_batch(self, true_dist, witness, prims, label, unknown, keys):
        cfg = self.config
        b = keys.shape[0]
        k_count, k_act = jax.vmap(lambda k: tuple(jax.random.split(k)))(keys)
        n_actions = jax.vmap(lambda k: jax.random.randint(
            k, (), cfg.min_actions, cfg.max_actions + 1))(k_count)
        world = GeometricWorld(true_dist=true_dist)
        q = witness[:, 0]
        free = jnp.zeros((b,) + self.grid.shape, bool)
        contact_map = jnp.zeros_like(free)
        touched = jnp.zeros(label.shape, bool)
        obstacle = jnp.asarray(ROLE)[label] != STRUCTURE
        for a in range(cfg.max_actions):
            ka = jax.vmap(jax.random.fold_in, in_axes=(0, None))(k_act, a)
            paths = jax.vmap(self._action_path)(ka, q, witness)
            n_vert = jnp.where(a < n_actions, cfg.edges + 1, 1).astype(jnp.int32)
            ex = self.executor(paths, n_vert, world, ka)
            est = self.localizer(ex, free, jax.vmap(lambda k: jax.random.fold_in(k, 7))(ka))
            free, contact_map = jax.vmap(self._fold, in_axes=(0, 0, 0, 0, None))(
                free, contact_map, ex, est, unknown)
            sd = jax.vmap(signed_distance)(prims, ex.truth.contact_point)  # (B, N)
            nearest = jnp.argmin(sd, axis=-1)
            hit = ex.contact[:, None] & (jnp.arange(label.shape[1]) == nearest[:, None])
            touched = touched | (hit & obstacle)
            q = ex.q_end
        partial = jax.vmap(partial_map, in_axes=(0, 0, None))(free, contact_map, unknown)
        partial = self._crop(partial)
        centers = self._crop(jnp.moveaxis(self.grid.centers(), -1, 0))
        centers = jnp.moveaxis(centers, 0, -1)  # (X', Y', Z', 3)
        half = 0.5 * self.grid.voxel_size

        def target_of(p, t):
            sd = signed_distance(p, centers)  # (X', Y', Z', N)
            return jnp.any((sd <= half) & t, axis=-1)

        target = jax.vmap(target_of)(prims, touched if cfg.label == PAPER_LABEL else obstacle)
        return partial == 0.0, partial == 1.0, target, n_actions

    def __call__(self, seeds: np.ndarray, keys: jax.Array):
        """Samples for scene seeds (B,) and action keys (B,): dict of numpy arrays
        free / contact / target (B, X', Y', Z') bool, n_actions (B,) int32."""
        scenes = self.scenes(seeds)
        true_dist = self.executor.world_of(scenes).true_dist
        free, contact_map, target, n_act = self._run(
            true_dist, scenes.witness, scenes.primitives, scenes.label,
            jnp.asarray(scenes.unknown_mask()), keys)
        return {"free": np.asarray(free), "contact": np.asarray(contact_map),
                "target": np.asarray(target), "n_actions": np.asarray(n_act)}


__all__ = ["LABELS", "PAPER_LABEL", "DataConfig", "Generator", "action_keys", "contact_mark_of",
           "scene_seed", "witness_at"]
