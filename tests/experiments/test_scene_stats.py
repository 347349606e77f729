"""experiments.scene_stats against brute force in numpy: float64 signed distances of the
primitives, the swept volume stamped sphere by sphere from the voxelization rule, distances from
every unknown voxel centre to every kept witness sphere."""

import dataclasses
import json
import re
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import blindjax.robot as R
from blindjax.errors import ConfigError
from blindjax.world import BOX, CYLINDER, n_samples, swept_margin
from blindjax.world.scenes import ROLE, common, generate, preset, sample_seeds
from experiments import scene_stats
from experiments.runner.app import compose

ROBOT = R.ur10e()


def _sdf(kind, pose, size, p):
    """float64 signed distances of points p (M, 3) to one primitive."""
    local = (p - pose[:3, 3]) @ pose[:3, :3]
    if kind == BOX:
        q = np.abs(local) - size
        return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)
    if kind == CYLINDER:
        q = np.stack([np.linalg.norm(local[:, :2], axis=-1) - size[0],
                      np.abs(local[:, 2]) - size[1]], -1)
        return np.linalg.norm(np.maximum(q, 0), axis=-1) + np.minimum(q.max(-1), 0)
    z = np.clip(local[:, 2], -size[1], size[1])
    return np.linalg.norm(local - np.stack([0 * z, 0 * z, z], -1), axis=-1) - size[0]


def _obstacles(scenes, i):
    p = scenes.primitives
    keep = np.asarray(p.valid[i]) & (ROLE[np.asarray(scenes.label[i])] == common.OBSTACLE)
    return [(int(p.kind[i, j]), np.asarray(p.pose[i, j], np.float64),
             np.asarray(p.size[i, j], np.float64)) for j in np.flatnonzero(keep)]


def _swept_numpy(grid, q0, q1):
    """bool (X, Y, Z): each sample sphere (c, r), t = k / T, k = 1..T, occupies the voxels v
    with |v - g| <= r + |c - g| + voxel / 4, g the voxel holding c (world/swept.py's rule)."""
    q0, q1 = np.asarray(q0, np.float64), np.asarray(q1, np.float64)
    t = np.arange(1, n_samples(ROBOT, grid, q0, q1) + 1)[:, None] / n_samples(ROBOT, grid, q0, q1)
    spheres = np.asarray(R.link_spheres(ROBOT, jnp.asarray((1 - t) * q0 + t * q1)),
                         np.float64).reshape(-1, 4)
    vs, origin, shape = grid.voxel_size, np.asarray(grid.origin, np.float64), grid.shape
    g = np.floor((spheres[:, :3] - origin) / vs).astype(int)
    reach = (spheres[:, 3] + np.linalg.norm(spheres[:, :3] - (origin + (g + 0.5) * vs), axis=-1)
             + swept_margin(grid)) / vs
    w = int(np.ceil(reach.max()))
    ax = np.arange(-w, w + 1)
    off = np.stack(np.meshgrid(ax, ax, ax, indexing="ij"), -1).reshape(-1, 3)
    out = np.zeros(shape, bool)
    for s in range(len(spheres)):
        v = g[s] + off[(off ** 2).sum(-1) <= reach[s] ** 2]
        v = v[np.all((v >= 0) & (v < shape), axis=1)]
        out[tuple(v.T)] = True
    return out


@pytest.fixture(scope="module")
def record():
    return scene_stats.report("pipes", n_scenes=2, preset="v1", seed=5, plan=False)


def test_report_matches_brute_force(record):
    scenes = sample_seeds("pipes", np.asarray(record["seeds"], np.uint32), preset("pipes", "v1"))
    grid, per = scenes.grid, record["per_scene"]
    centres = np.asarray(grid.centers(), np.float64)
    for i in range(scenes.n):
        occ = np.asarray(scenes.occupancy[i])
        assert per["fill"][i] == pytest.approx(occ[scenes.unknown_mask()].mean(), abs=1e-12)
        obstacles = _obstacles(scenes, i)
        assert per["n_obstacles"][i] == len(obstacles)
        swept = _swept_numpy(grid, scenes.q_start[i], scenes.q_goal[i])
        assert per["straight_collides"][i] == bool((swept & occ).any())
        met = sum(bool((_sdf(k, p, s, centres[swept]) <= 0.5 * grid.voxel_size).any())
                  for k, p, s in obstacles)
        assert per["straight_obstacles"][i] == met
        # witness clearance over every link at 8 samples per witness edge
        w = np.asarray(scenes.witness[i], np.float64)
        q = np.array([w[e] + (w[e + 1] - w[e]) * k / 8 for e in range(len(w) - 1)
                      for k in range(8)] + [w[-1]])
        sph = np.asarray(R.link_spheres(ROBOT, jnp.asarray(q)), np.float64).reshape(-1, 4)
        gap = min((_sdf(k, p, s, sph[:, :3]) - sph[:, 3]).min() for k, p, s in obstacles)
        assert per["witness_clearance_m"][i] == pytest.approx(gap, abs=1e-5)
        # reserved tube: unknown voxel centres within clearance of a kept sphere
        kept = np.asarray(generate.witness_spheres(ROBOT, jnp.asarray(w, jnp.float32), 3),
                          np.float64)
        pts = centres[scenes.unknown_slices].reshape(-1, 3)
        inside = np.zeros(len(pts), bool)
        for chunk in np.array_split(np.arange(len(kept)), 8):
            d = np.linalg.norm(pts[:, None] - kept[None, chunk, :3], axis=-1)
            inside |= (d <= kept[None, chunk, 3] + scenes.config.clearance).any(1)
        assert per["reserved_tube"][i] == pytest.approx(inside.mean(), abs=2 / len(pts))


def test_summary_and_files(record, tmp_path):
    s = record["summary"]
    assert s["straight_collides"]["mean"] == 1.0                    # scenes are blocked
    assert s["fill"]["min"] <= s["fill"]["mean"] <= s["fill"]["max"]
    assert record["config"]["clearance"] == 0.04 and record["preset"] == "v1"
    assert "first_plan" not in record["per_scene"] and record["first_plan_settings"] is None
    path = scene_stats.figure(record, tmp_path / "f.png")
    assert path.stat().st_size > 10_000
    json.dumps(record)


def test_settings_take_presets_and_overrides():
    cfg = scene_stats.settings("shelf", "v1", {"clearance": 0.02, "max_blockers": 4})
    assert cfg == dataclasses.replace(preset("shelf", "v1"), clearance=0.02, max_blockers=4)
    with pytest.raises(ValueError, match="direct_probability=2"):
        scene_stats.settings("pipes", None, {"direct_probability": 2})


@pytest.mark.slow
def test_first_plan_outcomes():
    """With only the valve in the cabinet Ŵ's first plan reaches the goal (a chunk of the 2
    scenes, not the CPU's default 8 with copies, and a smaller node table: the same code path)."""
    rec = scene_stats.report("empty", n_scenes=2, preset="v1", seed=0, plan=True,
                             plan_timeout_s=120.0, capacity=2 ** 16, chunk=2)
    assert rec["per_scene"]["first_plan"] == ["success", "success"]
    assert rec["summary"]["first_plan_success"] == 1.0


def test_the_app_writes_into_out_not_the_checkout(record, tmp_path):
    figures = Path("results/figures")
    before = set(figures.glob("*"))
    out = tmp_path / "stats"
    got = scene_stats.main(["domain=pipes", "domain.preset=v1", "scenes=2", "seed=5",
                            "plan=false", f"out={out}"])
    assert got["per_scene"] == record["per_scene"] and got["config"] == record["config"]
    (path,) = out.glob("pipes_v1_*.json")
    assert json.loads(path.read_text())["seeds"] == record["seeds"]
    assert path.with_suffix(".png").stat().st_size > 1000
    assert set(figures.glob("*")) == before


@pytest.mark.parametrize("args, message", [
    (["scenes=0"], "config key scenes=0: must be >= 1"),
    (["domain.max_blockers=-1"], "config key domain.max_blockers=-1: must be >= 0"),
    (["domain.preset=nope"], "config key domain.preset='nope': must be one of"),
])
def test_bad_settings_are_refused_naming_the_key(args, message, tmp_path):
    with pytest.raises(ConfigError, match=re.escape(message)):
        scene_stats.options(compose("scene_stats", args + [f"out={tmp_path}"]))
