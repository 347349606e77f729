"""Training data for the occupancy predictors (paper, "Training Data for Occupancy Predictor").

One sample: a random scene, 1–7 random actions executed with the geometric backend and the
oracle localizer (the loop's own stages), folded into a partial map exactly as the loop folds
an execution (`blindjax.occupancy.partial_map`), and the target: the occupancy of
the objects the robot touched, every other voxel free (the paper restricts supervision to the
interacted objects).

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
from blindjax.occupancy.partial_map import (
    CONTACT_MARK,
    CONTACT_MARK_RADIUS_M,
    check_mark,
    contact_marks,
    partial_map,
)
from blindjax.sim.geometric import GeometricBackend, GeometricWorld
from blindjax.world import signed_distance
from blindjax.world.scenes import ROLE, get_domain, sample_seeds
from blindjax.world.scenes.common import STRUCTURE

SPLITS = ("train", "val", "test")
_SPLIT_STRIDE = 1 << 30  # scene seeds of split s lie in [s * 2^30, (s + 1) * 2^30)


@dataclasses.dataclass(frozen=True)
class DataConfig:
    """How a sample's actions are drawn (the module docstring gives the reasons).

    min_actions, max_actions: actions per sample, uniform (paper: 1–7).
    edges: edges per action (equal joint-space steps). noise_rad: std of the waypoint's
    joint noise. progress_min: the waypoint's witness fraction u ~ U(progress_min, 1).
    contact_mark, contact_mark_radius_m: how a contact is marked (`occupancy.partial_map`), as
    the loop's settings of the same names (train with the loop's own; the defaults are one).
    """

    min_actions: int = 1
    max_actions: int = 7
    edges: int = 24
    noise_rad: float = 0.25
    progress_min: float = 0.3
    contact_mark: str = CONTACT_MARK
    contact_mark_radius_m: float = CONTACT_MARK_RADIUS_M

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
        check_mark(self.contact_mark, self.contact_mark_radius_m)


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

    def __init__(self, domain: str, config: DataConfig = DataConfig(), domain_config=None):
        self.domain, self.config = domain, config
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
        (x0, y0, z0), (nx, ny, nz) = self.offset, self.shape
        return w[..., x0:x0 + nx, y0:y0 + ny, z0:z0 + nz]

    def _action_path(self, key, q, witness):
        """(edges + 1, 6) straight path from q to a random waypoint around the witness."""
        cfg, robot = self.config, self.robot
        ku, kn = jax.random.split(key)
        u = jax.random.uniform(ku, (), minval=cfg.progress_min, maxval=1.0)
        goal = witness_at(witness, u) + cfg.noise_rad * jax.random.normal(kn, (6,))
        goal = jnp.clip(goal, robot.q_min, robot.q_max)
        t = jnp.linspace(0.0, 1.0, cfg.edges + 1)[:, None]
        return (1.0 - t) * q + t * goal

    def _mark(self, contact_map, free, q_col, point, mark, unknown):
        """One scene's contact voxels with this contact marked (the loop's rule)."""
        cfg = self.config
        marks = contact_marks(self.grid, self.robot, cfg.contact_mark, cfg.contact_mark_radius_m,
                              q_col, point, unknown & ~free)
        return (contact_map | (mark & marks)) & unknown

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
            free = free | (ex.free & unknown)
            mark = ex.contact & est.valid
            contact_map = jax.vmap(self._mark, in_axes=(0, 0, 0, 0, 0, None))(
                contact_map, free, ex.q_col, est.point, mark, unknown)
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

        target = jax.vmap(target_of)(prims, touched)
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


def to_input(free, contact_map) -> np.ndarray:
    """The partial map (..., X', Y', Z') float32 in {0, 0.5, 1} from its free / contact bits
    (free wins, as in `blindjax.occupancy.partial_map`)."""
    x = np.where(contact_map, 1.0, 0.5)
    return np.where(free, 0.0, x).astype(np.float32)


# --------------------------------------------------------------------------------------------
# Storage: bit-packed compressed shards and a manifest


def pack(bits: np.ndarray) -> np.ndarray:
    """(n, X', Y', Z') bool -> (n, ceil(X'Y'Z' / 8)) uint8."""
    return np.packbits(bits.reshape(bits.shape[0], -1), axis=1)


def unpack(packed: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """The inverse of `pack`: (n, bytes) uint8 -> (n, *shape) bool."""
    size = int(np.prod(shape))
    return np.unpackbits(packed, axis=1, count=size).reshape((-1,) + tuple(shape)).astype(bool)


def shard_name(split: str, start: int) -> str:
    return f"{split}-{start:08d}.npz"


def save_shard(path, samples: dict, seeds: np.ndarray, index: np.ndarray) -> None:
    """One shard: the samples' bit planes (packed, compressed), n_actions, scene seeds, index."""
    tmp = str(path) + ".tmp.npz"
    np.savez_compressed(tmp, free=pack(samples["free"]), contact=pack(samples["contact"]),
                        target=pack(samples["target"]), n_actions=samples["n_actions"],
                        scene_seed=seeds, index=index)
    import os

    os.replace(tmp, path)  # a shard cut off mid-write never looks complete


def load_split(root, split: str):
    """(inputs (n, X', Y', Z') float32 in {0, 0.5, 1}, targets (n, X', Y', Z') float32 in
    {0, 1}) of one split of a data set written by `experiments.gen_data` (its manifest.json
    names the shards). ValueError naming the file when a shard is missing or damaged."""
    import json
    from pathlib import Path

    root = Path(root)
    manifest_path = root / "manifest.json"
    if not manifest_path.is_file():
        raise ValueError(f"no data set at {root}: {manifest_path} is missing "
                         f"(write one with python -m experiments.gen_data)")
    manifest = json.loads(manifest_path.read_text())
    shape = tuple(manifest["shape"])
    xs, ys = [], []
    for name in manifest["shards"][split]:
        path = root / name
        try:
            with np.load(path) as z:
                free, con, tgt = (unpack(z[k], shape) for k in ("free", "contact", "target"))
        except (OSError, ValueError, KeyError) as err:
            raise ValueError(f"data shard {path} is missing or damaged: {err}") from err
        xs.append(to_input(free, con))
        ys.append(tgt.astype(np.float32))
    if not xs:
        raise ValueError(f"data set {root} has no {split!r} shards")
    return np.concatenate(xs), np.concatenate(ys)
