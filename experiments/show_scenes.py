"""Sample both scene domains, print a summary and timings, render one scene of each.

    MUJOCO_GL=egl python experiments/show_scenes.py [--n 32] [--batch-size 32] [--no-render]

Writes results/figures/scene_pipes.png and results/figures/scene_shelf.png, and prints per
domain: obstacle counts, occupancy fractions (whole grid, unknown region, known part), the
joint distance between start and goal, and the rates of `blindjax.world.scenes.generate.
benchmark` (geometry + rasterization, full attempts with the collision checks, accepted scenes
per second) on the current JAX device.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import jax
import numpy as np

from blindjax.world import scenes as S
from blindjax.world.scenes import common, generate

ROOT = Path(__file__).resolve().parent.parent


def summary(scenes: S.Scenes) -> dict[str, str]:
    valid = np.asarray(scenes.primitives.valid)
    labels = np.asarray(scenes.label)
    out = {}
    for k, name in enumerate(common.LABELS):
        if common.ROLE[k] == common.STRUCTURE:
            continue
        c = ((labels == k) & valid).sum(1)
        if c.any():
            out[name] = f"{c.min()}-{c.max()} (mean {c.mean():.1f})"
    occ = np.asarray(scenes.occupancy)
    mask = scenes.unknown_mask()
    inside = scenes.crop_unknown(occ)
    out["occupied (grid)"] = f"{occ.mean():.3f}"
    out["occupied (unknown region)"] = f"{inside.mean():.3f} (min {inside.mean((1, 2, 3)).min():.3f}, max {inside.mean((1, 2, 3)).max():.3f})"
    out["known voxels"] = f"{np.asarray(scenes.known_occupancy).mean() / (~mask).mean():.3f} of the known part"
    dq = np.abs(np.asarray(scenes.q_goal) - np.asarray(scenes.q_start)).max(1)
    out["|q_goal - q_start|_inf"] = f"{dq.mean():.2f} rad (max {dq.max():.2f})"
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=32, help="scenes per domain")
    parser.add_argument("--batch-size", type=int, default=32)
    parser.add_argument("--no-render", action="store_true")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "figures")
    args = parser.parse_args(argv)
    print(f"JAX devices: {jax.devices()}")
    g = S.CABINET
    print(f"grid {g.grid_shape} x {g.voxel_size} m from {g.grid_origin}; unknown region offset "
          f"{g.unknown_offset} shape {g.unknown_shape}; interior {g.lo.round(3).tolist()} .. "
          f"{g.hi.round(3).tolist()}")
    for domain in ("pipes", "shelf"):
        bench = generate.benchmark(domain, args.n, batch_size=args.batch_size)
        scenes = S.sample(domain, jax.random.key(0), args.n, batch_size=args.batch_size)
        print(f"\n== {domain}: {S.get_domain(domain).description}")
        for k, v in summary(scenes).items():
            print(f"  {k:28s} {v}")
        print(f"  compile: geometry {bench['compile_geometry_s']:.1f} s, full "
              f"{bench['compile_attempts_s']:.1f} s")
        print(f"  geometry + rasterization   {bench['geometry_per_s']:.1f} attempts/s")
        print(f"  + distance field + checks  {bench['attempts_per_s']:.1f} attempts/s")
        print(f"  accepted scenes            {bench['scenes_per_s']:.1f} scenes/s "
              f"(acceptance {bench['acceptance']:.2f})")
        if not args.no_render:
            from blindjax.world.scenes import render

            # picture the most cluttered of the first 8 scenes
            obstacle = common.ROLE[np.asarray(scenes.label[:8])] == common.OBSTACLE
            i = int(np.argmax((obstacle & np.asarray(scenes.primitives.valid[:8])).sum(1)))
            path = render.render_scene(scenes, i, args.out / f"scene_{domain}.png", 640, 480)
            print(f"  wrote {os.path.relpath(path, ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
