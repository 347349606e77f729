"""Scene pictures (skipped with the reason where no OpenGL context can be made)."""

import os
import sys

if "mujoco" not in sys.modules and not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")  # effective only before MuJoCo's first import

import jax
import mujoco
import numpy as np
import pytest
from PIL import Image

from blindjax.world.scenes import render, sample


def _gl_or_skip():
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='0.1'/></worldbody>"
                                           "</mujoco>")
    try:
        renderer = mujoco.Renderer(model, 16, 16)
    except Exception as exc:  # noqa: BLE001 - any GL failure means "cannot render here"
        pytest.skip(f"no OpenGL context ({render.gl_error(exc)})")
    renderer.close()


def test_gl_error_tells_the_user_what_to_set():
    msg = str(render.gl_error(RuntimeError("no display")))
    assert "MUJOCO_GL=egl" in msg and "MUJOCO_GL=osmesa" in msg


def test_render_scene_writes_a_picture(tmp_path):
    _gl_or_skip()
    scenes = sample("empty", jax.random.key(0), 1)
    path = render.render_scene(scenes, 0, tmp_path / "scene.png", width=160, height=120)
    assert os.path.getsize(path) > 1000
    image = np.asarray(Image.open(path).convert("RGB"))
    assert image.shape == (120, 2 * 160, 3)
    assert image.std() > 10.0                       # not a uniform image
    # the arm (grey / blue ghost) and the cabinet are in the picture, not only the sky
    assert len(np.unique(image.reshape(-1, 3) // 32, axis=0)) > 8
    with pytest.raises(ValueError, match="width and height"):
        render.render_views(scenes, 0, width=4, height=4)
