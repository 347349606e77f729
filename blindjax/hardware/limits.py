"""The path check every `backend=rtde` motion passes before any command is sent.

`check_path(robot, config, path, tool)` returns the path (L, 6) as float64 when every vertex
is within the joint limits and every joint origin (DH frames 1–6) and the TCP point, along
every edge (`config.check_samples` samples each), stays inside the workspace box and reach;
else `PathRefused` naming the vertex, joint, frame or sample and the limit. The speed itself
is bounded by `RTDEConfig`'s hard caps (`blindjax.hardware.caps`), far below the UR10e's limits.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from blindjax.hardware.config import RTDEConfig
from blindjax.hardware.faults import PathRefused
from blindjax.robot import link_frames
from blindjax.robot.tool import Tool


def check_path(robot, config: RTDEConfig, path, tool: Tool | None = None) -> np.ndarray:
    """The path (L, 6) as float64 if it keeps every limit (module docstring); else PathRefused."""
    path = np.asarray(path, np.float64)
    if path.ndim != 2 or path.shape[1] != 6 or len(path) < 1:
        raise PathRefused(f"path must have shape (L, 6), got {path.shape}")
    if not np.all(np.isfinite(path)):
        raise PathRefused(f"path has a non-finite value at {np.argwhere(~np.isfinite(path))[0].tolist()}")
    lo, hi = np.asarray(robot.q_min, np.float64), np.asarray(robot.q_max, np.float64)
    bad = np.argwhere((path < lo - 1e-9) | (path > hi + 1e-9))
    if len(bad):
        i, j = bad[0]
        raise PathRefused(f"vertex {i} joint {j + 1}: q = {path[i, j]:.4f} rad is outside the joint "
                          f"limits [{lo[j]:.4f}, {hi[j]:.4f}]")
    edges = np.stack([path, path]) if len(path) == 1 else np.stack([path[:-1], path[1:]])
    t = np.linspace(0.0, 1.0, config.check_samples)
    qs = edges[0][:, None] + t[None, :, None] * (edges[1] - edges[0])[:, None]
    frames = np.asarray(link_frames(robot, jnp.asarray(qs, jnp.float32)), np.float64)
    points = frames[..., 1:, :3, 3]  # (E, S, 6, 3): DH frames 1..6
    names = [f"DH frame {k}'s origin" for k in range(1, 7)]
    if tool is not None and any(tool.tcp[:3]):
        tcp = frames[..., 6, :3, :3] @ np.asarray(tool.tcp[:3]) + frames[..., 6, :3, 3]
        points = np.concatenate([points, tcp[..., None, :]], axis=-2)
        names.append("the TCP")
    wlo, whi = np.asarray(config.workspace_lo), np.asarray(config.workspace_hi)
    outside = np.any((points < wlo) | (points > whi), -1)
    outside |= np.linalg.norm(points[..., :2], axis=-1) > config.max_reach
    bad = np.argwhere(outside)
    if len(bad):
        e, s, k = bad[0]
        raise PathRefused(f"edge {e} (sample {s}/{config.check_samples - 1}): {names[k]} "
                          f"[{', '.join(f'{v:.3f}' for v in points[e, s, k])}] m leaves the workspace "
                          f"{list(config.workspace_lo)}..{list(config.workspace_hi)} "
                          f"(reach {config.max_reach} m)")
    return path


__all__ = ["PathRefused", "check_path"]
