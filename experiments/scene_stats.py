"""What a scene distribution looks like (issue 16, "Paper fidelity"): how much of the unknown
region its obstacles fill, how the straight start-goal motion meets them, how much room the
witness path has, and how often Ŵ_unknown's first plan reaches the goal untouched.

A Hydra app over the same `domain` group as `experiments.run` (conf/scene_stats.yaml):

    python -m experiments.scene_stats domain=pipes [scenes=16 seed=0 plan=true
        plan_timeout_s=60 capacity=262144 chunk=null out=DIR figure=true]
    python -m experiments.scene_stats domain=shelf domain.preset=v1 domain.clearance=0.02
    python -m experiments.scene_stats -m domain=pipes,shelf domain.max_blockers=4,8 plan=false

Prints a summary and writes <out>/<domain>_<settings>_<device>.json (the settings, per-scene
values, their summaries, device, jax version) and its histograms beside it as .png (figure=false:
none); out defaults to the job's run directory (`out=results/scene_stats` to ship them). A scene
takes about 1 s to generate on a CPU and a batch of first plans tens of seconds: the default 16
scenes suit a CPU; give scenes=200 on a GPU. Scenes are seeds seed .. seed + n - 1, not filtered
by the runner's solvability check.

Per scene:
  fill                 occupied fraction of the unknown region (obstacles and target)
  n_obstacles          obstacle primitives (pipes; partitions and objects)
  straight_collides    S(q_start, q_goal), the straight joint motion's swept volume, meets the
                       occupancy (1 by construction: scenes are "blocked")
  straight_obstacles   obstacle primitives whose voxels that swept volume meets
  witness_clearance_m  smallest gap between any obstacle and the witness path's spheres (every
                       link, WITNESS_STEPS samples per edge); None without obstacles
  reserved_tube        fraction of the unknown region within `clearance` of the spheres the
                       generator keeps clear (`generate.witness_spheres`): no obstacle enters it
  first_plan           plan once from the start with Ŵ_unknown on an empty partial map (all
                       unknown at 0.5: nothing pruned), execute on the geometric backend:
                       "success" (goal reached, no contact), "contact", or the plan's failure
                       (the plan has a wall-clock limit: plan_timeout_s, machine dependent)
"""

from __future__ import annotations

import experiments.runner.fast_compile  # noqa: F401  (before JAX starts: blindjax's imports start it)

# isort: split
import dataclasses
import json
import re
import time
from pathlib import Path

import hydra
import jax
import jax.numpy as jnp
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

import blindjax.robot as robot_lib
from blindjax.compose import build_loop
from blindjax.loop import Loop, LoopConfig, task_of
from blindjax.planning.search import SearchSettings
from blindjax.world import scenes as scene_lib
from blindjax.world import signed_distance, swept_volume
from blindjax.world.scenes import common, generate
from experiments.runner.app import compose, launch, one_line_errors, value
from experiments.runner.bench_io import device_name
from experiments.runner.config import CONFIG_DIR, SettingError, domain_config_of

WITNESS_STEPS = 8
GEOMETRY = ("fill", "n_obstacles", "straight_collides", "straight_obstacles",
            "witness_clearance_m", "reserved_tube")
COUNTS = ("n_obstacles", "straight_obstacles")


def settings(domain: str, preset: str | None = None, overrides: dict | None = None):
    """The domain's settings: a preset (None = the defaults) with `overrides` replaced (the
    rule of every entry point's `domain.preset=... domain.KNOB=...`)."""
    return domain_config_of(OmegaConf.create(
        {"name": domain, "preset": preset, "source": None, **(overrides or {})}))


def _obstacles(scenes, i):
    """Scene i's primitives with only the obstacles valid."""
    prims = jax.tree.map(lambda x: x[i], scenes.primitives)
    obstacle = common.ROLE[np.asarray(scenes.label[i])] == common.OBSTACLE
    return prims.replace(valid=prims.valid & jnp.asarray(obstacle))


@jax.jit
def _within(points, spheres, margin):
    """(M,) bool: point m lies within `margin` of some sphere (P, 4); chunks of 1024 points."""
    m = points.shape[0]
    pad = -m % 1024
    chunks = jnp.concatenate([points, jnp.zeros((pad, 3))]).reshape(-1, 1024, 3)
    reach2 = (spheres[:, 3] + margin) ** 2

    def one(c):
        d2 = jnp.sum((c[:, None] - spheres[None, :, :3]) ** 2, axis=-1)
        return jnp.any(d2 <= reach2, axis=-1)

    return jax.lax.map(one, chunks).reshape(-1)[:m]


def dense_witness(witness: np.ndarray, steps: int = WITNESS_STEPS) -> np.ndarray:
    """(M, 6) -> ((M - 1) * steps + 1, 6): each edge sampled at t = k / steps."""
    t = np.arange(steps)[:, None] / steps
    edges = witness[:-1, None] * (1.0 - t) + witness[1:, None] * t
    return np.concatenate([edges.reshape(-1, witness.shape[1]), witness[-1:]])


def scene_geometry(scenes, i: int, robot) -> dict[str, float]:
    """The GEOMETRY metrics of scene i (module docstring)."""
    grid, cfg = scenes.grid, scenes.config
    obstacles = _obstacles(scenes, i)
    occ = np.asarray(scenes.occupancy[i])
    swept = np.asarray(swept_volume(grid, robot, scenes.q_start[i], scenes.q_goal[i]))
    # rasterize's rule per primitive: the voxels within half a voxel of it
    at_swept = jnp.asarray(np.asarray(grid.centers())[swept])
    met = np.asarray(signed_distance(obstacles, at_swept) <= 0.5 * grid.voxel_size).any(0)
    witness = np.asarray(scenes.witness[i])
    spheres = robot_lib.link_spheres(robot, jnp.asarray(dense_witness(witness))).reshape(-1, 4)
    gap = float(jnp.min(signed_distance(obstacles, spheres[:, :3]) - spheres[:, 3:4]))
    kept = generate.witness_spheres(robot, jnp.asarray(witness), cfg.clearance_from_link)
    unknown = jnp.asarray(grid.centers())[scenes.unknown_slices].reshape(-1, 3)
    return {"fill": float(occ[scenes.unknown_slices].mean()),
            "n_obstacles": int(np.asarray(obstacles.valid).sum()),
            "straight_collides": bool((swept & occ).any()),
            "straight_obstacles": int(met.sum()),
            "witness_clearance_m": gap if np.isfinite(gap) else None,
            "reserved_tube": float(jnp.mean(_within(unknown, kept, cfg.clearance)))}


def first_plan_loop(scenes, robot, plan_timeout_s: float, capacity: int) -> Loop:
    """A one-iteration Ŵ_unknown loop with the geometric backend and the oracle localizer."""
    config = LoopConfig(max_iters=1, search=SearchSettings(timeout_s=plan_timeout_s,
                                                          capacity=capacity))
    return build_loop(scenes.domain, planner="wunknown", loop=config, robot=robot)


def first_plan(loop: Loop, scenes) -> list[str]:
    """Per scene: "success", "contact" or the plan's failure (loop.FAILURES)."""
    m = loop.run(task_of(scenes), loop.executor.world_of(scenes), np.asarray(scenes.seeds))
    return ["success" if ok else "contact" if hit else str(why)
            for ok, hit, why in zip(m["success"], m["num_contacts"] > 0, m["failure"])]


def summarize(per_scene: dict[str, list]) -> dict:
    out = {}
    for key, values in per_scene.items():
        if key == "first_plan":
            names, counts = np.unique(values, return_counts=True)
            out["first_plan_success"] = float(np.mean(np.asarray(values) == "success"))
            out["first_plan_outcomes"] = {str(k): int(c) for k, c in zip(names, counts)}
            continue
        v = np.asarray([x for x in values if x is not None], np.float64)
        out[key] = None if v.size == 0 else {
            "mean": float(v.mean()), "median": float(np.median(v)), "min": float(v.min()),
            "max": float(v.max())}
    return out


def report(domain: str, n_scenes: int = 16, preset: str | None = None, seed: int = 0,
           overrides: dict | None = None, plan: bool = True, plan_timeout_s: float = 60.0,
           capacity: int = 2 ** 18, chunk: int | None = None) -> dict:
    """The statistics of scenes seed .. seed + n_scenes - 1 (see the module docstring).

    Scenes are generated and planned `chunk` at a time (default: 8 on a CPU, all of them on
    an accelerator); a short last chunk is padded with copies of its last scene.
    """
    config = settings(domain, preset, overrides)
    robot = robot_lib.ur10e()
    chunk = chunk or (8 if jax.default_backend() == "cpu" else n_scenes)
    seeds = np.arange(seed, seed + n_scenes, dtype=np.uint32)
    per_scene = {k: [] for k in GEOMETRY + (("first_plan",) if plan else ())}
    loop = None
    t0 = time.perf_counter()
    with tqdm(total=n_scenes, desc=f"{domain} scenes", unit="scene") as bar:
        for start in range(0, n_scenes, chunk):
            batch = seeds[start:start + chunk]
            scenes = scene_lib.sample_seeds(domain, batch, config)
            for i in range(scenes.n):
                for k, v in scene_geometry(scenes, i, robot).items():
                    per_scene[k].append(v)
            if plan:
                loop = loop or first_plan_loop(scenes, robot, plan_timeout_s, capacity)
                padded = scenes.take(np.minimum(np.arange(chunk), len(batch) - 1))
                per_scene["first_plan"] += first_plan(loop, padded)[:len(batch)]
            bar.update(len(batch))
    return {"domain": domain, "preset": preset, "overrides": overrides or {},
            "config": dataclasses.asdict(config), "scenes": n_scenes,
            "seeds": [int(s) for s in seeds],
            "first_plan_settings": {"planner": "wunknown", "max_iters": 1,
                                    "plan_timeout_s": plan_timeout_s, "capacity": capacity}
            if plan else None,
            "summary": summarize(per_scene), "per_scene": per_scene,
            "seconds": time.perf_counter() - t0, "device": device_name(),
            "jax": jax.__version__, "backend": jax.default_backend(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S")}


def figure(record: dict, path: Path) -> Path:
    """Histograms of the per-scene values and a bar chart of the first-plan outcomes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    per = record["per_scene"]
    keys = [k for k in GEOMETRY if k != "straight_collides"] + (
        ["first_plan"] if "first_plan" in per else [])
    fig, axes = plt.subplots(2, 3, figsize=(12, 6.5))
    for ax, key in zip(axes.flat, keys):
        if key == "first_plan":
            outcomes = record["summary"]["first_plan_outcomes"]
            ax.bar(list(outcomes), list(outcomes.values()))
            ax.set_title(f"first Ŵ plan (success {record['summary']['first_plan_success']:.2f})")
            continue
        values = [v for v in per[key] if v is not None]
        if key in COUNTS and values:
            bins = np.arange(min(values), max(values) + 2) - 0.5
        else:
            bins = min(20, max(5, len(values) // 3))
        ax.hist(values, bins=bins)
        ax.set_title(key)
        if key == "witness_clearance_m":
            ax.axvline(record["config"]["clearance"], color="k", ls="--", label="clearance")
            ax.legend()
    for ax in list(axes.flat)[len(keys):]:
        ax.axis("off")
    fig.suptitle(f"{record['domain']} ({_settings_name(record)}), {record['scenes']} scenes, "
                 f"straight motion collides in "
                 f"{record['summary']['straight_collides']['mean']:.2f}; {record['device']}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _settings_name(record: dict) -> str:
    name = record["preset"] or "default"
    return name + "".join(f"-{k}{v}" for k, v in sorted(record["overrides"].items()))


def _slug(text: str) -> str:
    return re.sub(r"[^a-z0-9.]+", "-", text.lower()).strip("-")[:60]


def print_summary(record: dict) -> None:
    print(f"{record['domain']} ({_settings_name(record)}): {record['scenes']} scenes on "
          f"{record['device']} in {record['seconds']:.0f} s")
    for key, s in record["summary"].items():
        if isinstance(s, dict) and "mean" in s:
            print(f"  {key:20s} mean {s['mean']:.4f}  median {s['median']:.4f}  "
                  f"[{s['min']:.4f}, {s['max']:.4f}]")
        else:
            print(f"  {key:20s} {s}")


def options(cfg: DictConfig) -> dict:
    """Composed config -> `report`'s keyword arguments and `out` (plain values)."""
    for key in ("scenes", "capacity"):
        if cfg[key] < 1:
            raise SettingError(key, cfg[key], ">= 1")
    if cfg.seed < 0:
        raise SettingError("seed", cfg.seed, ">= 0")
    if not cfg.plan_timeout_s > 0:
        raise SettingError("plan_timeout_s", cfg.plan_timeout_s, "> 0")
    if cfg.chunk is not None and cfg.chunk < 1:
        raise SettingError("chunk", cfg.chunk, ">= 1 or null (8 on a CPU, all on a GPU)")
    knobs = {k: v for k, v in OmegaConf.to_container(cfg.domain).items()
             if k not in ("name", "preset", "source") and v is not None}
    domain_config_of(cfg.domain)  # a bad knob or preset is refused before any scene is made
    return dict(domain=str(cfg.domain.name), n_scenes=int(cfg.scenes), preset=cfg.domain.preset,
                seed=int(cfg.seed), overrides=knobs, plan=bool(cfg.plan),
                plan_timeout_s=float(cfg.plan_timeout_s), capacity=int(cfg.capacity),
                chunk=cfg.chunk, out=Path(value(cfg, "out")), figure=bool(cfg.figure))


def write(record: dict, out: Path, make_figure: bool = True) -> tuple[Path, Path | None]:
    """<out>/<domain>_<settings>_<device>.json and its figure beside it (.png)."""
    stem = f"{record['domain']}_{_slug(_settings_name(record))}_{_slug(record['device'])}"
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{stem}.json"
    path.write_text(json.dumps(record, indent=2) + "\n")
    return path, figure(record, path.with_suffix(".png")) if make_figure else None


def stats(cfg: DictConfig) -> dict:
    opts = options(cfg)
    out, make_figure = opts.pop("out"), opts.pop("figure")
    record = report(**opts)
    path, fig = write(record, out, make_figure)
    print_summary(record)
    print(f"wrote {path}" + (f" and {fig}" if fig else ""))
    return record


def main(argv: list[str]) -> dict:
    """`python -m experiments.scene_stats ARGV...` without a Hydra job (tests, notebooks)."""
    return stats(compose("scene_stats", argv))


@hydra.main(config_path=str(CONFIG_DIR), config_name="scene_stats", version_base="1.3")
@one_line_errors
def cli(cfg: DictConfig) -> None:
    stats(cfg)


if __name__ == "__main__":
    launch(cli, "experiments.scene_stats", {
        "--set": "domain.{}", "--preset": "domain.preset={}", "--no-plan": "plan=false",
        "--plan-timeout": "plan_timeout_s={}",
        "--figure": "figure=true (the figure goes beside the JSON, in out=)"})
