"""Offscreen pictures of a scene: the arm at q_start, a translucent ghost at q_goal.

Needs an OpenGL context. Headless machines need `MUJOCO_GL=egl` (GPU/EGL) or
`MUJOCO_GL=osmesa` (software) in the environment *before* MuJoCo is first imported; when
neither a display nor MUJOCO_GL is present and MuJoCo is not imported yet, this module selects
egl itself.
"""

from __future__ import annotations

import os
import sys

if "mujoco" not in sys.modules and not os.environ.get("MUJOCO_GL") and not os.environ.get(
        "DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

import mujoco
import numpy as np

from blindjax.world.scenes import common

GHOST_RGBA = (0.15, 0.55, 1.0, 0.35)
STRUCTURE_ALPHA = 0.18          # cabinet walls, counter and face frame (so the inside shows)
OPAQUE_STRUCTURE = ("wall0", "floor")  # the back wall (first wall) and the floor stay opaque

# (lookat, distance, azimuth, elevation) of the views, side by side in the image
VIEWS = (
    ((0.86, 0.0, -0.32), 2.3, 28.0, -47.0),    # from above the robot, front-right
    ((0.70, 0.0, -0.30), 2.1, 270.0, -10.0),   # from the +y side, through the side wall
)
_SKY = ('<asset><texture type="skybox" builtin="gradient" rgb1="1 1 1" rgb2="0.78 0.82 0.88" '
        'width="64" height="64"/></asset>')


def gl_error(exc: Exception) -> RuntimeError:
    backend = os.environ.get("MUJOCO_GL", "<unset>")
    return RuntimeError(
        f"MuJoCo could not create an OpenGL context (MUJOCO_GL={backend}): {exc}. On a headless "
        "machine set MUJOCO_GL=egl (GPU) or MUJOCO_GL=osmesa (software rendering) in the "
        "environment before Python imports mujoco.")


def _model(scenes: common.Scenes, i: int, width: int, height: int) -> mujoco.MjModel:
    xml = scenes.mjcf(i).replace("<worldbody>", _SKY + "\n  <worldbody>", 1)
    model = mujoco.MjModel.from_xml_string(xml)
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    model.vis.quality.offsamples = 8
    model.vis.headlight.ambient[:] = (0.35, 0.35, 0.35)
    model.vis.headlight.diffuse[:] = (0.55, 0.55, 0.55)
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        label = next((k for k, lab in enumerate(common.LABELS) if name.startswith(lab)
                      and name[len(lab):].isdigit()), None)
        if label is None or common.ROLE[label] != common.STRUCTURE:
            continue
        if name in OPAQUE_STRUCTURE or label == common.FLOOR:
            continue
        model.geom_rgba[g, 3] = STRUCTURE_ALPHA
    return model


def _robot_geoms(model: mujoco.MjModel, data: mujoco.MjData):
    """(type, size, pos, mat) of the arm's geoms in the current pose."""
    out = []
    for g in range(model.ngeom):
        if model.geom_bodyid[g] == 0:
            continue
        out.append((int(model.geom_type[g]), model.geom_size[g].copy(), data.geom_xpos[g].copy(),
                    data.geom_xmat[g].copy()))
    return out


def render_views(scenes: common.Scenes, i: int, width: int = 640, height: int = 480,
                 views=VIEWS) -> np.ndarray:
    """(height, width * len(views), 3) uint8 RGB image of scene i."""
    if width < 16 or height < 16:
        raise ValueError(f"width and height must be >= 16 pixels, got {width} x {height}")
    model = _model(scenes, i, width, height)
    data = mujoco.MjData(model)
    data.qpos[:] = np.asarray(scenes.q_goal[i], np.float64)
    mujoco.mj_forward(model, data)
    ghost = _robot_geoms(model, data)
    data.qpos[:] = np.asarray(scenes.q_start[i], np.float64)
    mujoco.mj_forward(model, data)
    try:
        renderer = mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # no display / no EGL / no OSMesa
        raise gl_error(exc) from exc
    try:
        option = mujoco.MjvOption()
        option.sitegroup[:] = 1
        images = []
        for lookat, distance, azimuth, elevation in views:
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FREE
            cam.lookat[:] = lookat
            cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
            renderer.update_scene(data, camera=cam, scene_option=option)
            scn = renderer.scene
            for gtype, size, pos, mat in ghost:
                if scn.ngeom >= scn.maxgeom:
                    break
                mujoco.mjv_initGeom(scn.geoms[scn.ngeom], gtype, size, pos, mat,
                                    np.asarray(GHOST_RGBA, np.float32))
                scn.ngeom += 1
            images.append(renderer.render().copy())
    finally:
        renderer.close()
    return np.concatenate(images, axis=1)


def render_scene(scenes: common.Scenes, i: int, path, width: int = 640, height: int = 480,
                 title: str | None = None) -> str:
    """Write a PNG of scene i (two views side by side, each width x height) to `path`."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(render_views(scenes, i, width, height))
    if title is None:
        valid = np.asarray(scenes.primitives.valid[i])
        labels = np.asarray(scenes.label[i])[valid]
        counts = [((labels == k).sum(), name) for k, name in enumerate(common.LABELS)
                  if common.ROLE[k] == common.OBSTACLE and (labels == k).any()]
        parts = [f"{c} {name}{'es' if name.endswith('x') else 's'}" if c > 1 else f"1 {name}"
                 for c, name in counts]
        title = (f"{scenes.domain}  seed {int(scenes.seeds[i])}: {', '.join(parts)}   "
                 "(solid: q_start, blue ghost: q_goal)")
    ImageDraw.Draw(image).text((8, 6), title, fill=(0, 0, 0))
    path = os.fspath(path)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    image.save(path)
    return path
