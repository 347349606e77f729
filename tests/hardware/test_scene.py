"""Scene files: the example loads; unsafe or malformed scenes are refused naming the field."""

import pathlib

import jax.numpy as jnp
import numpy as np
import pytest
import yaml

from blindjax.hardware.scene import SceneError, load_scene
from blindjax.robot import link_frames, ur10e

EXAMPLE = pathlib.Path(__file__).resolve().parents[2] / "conf" / "scene" / "emulator_shelf.yaml"


def _write(tmp_path, **changes):
    data = yaml.safe_load(EXAMPLE.read_text())
    data.update(changes)
    path = tmp_path / "scene.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_example_scene_loads_and_hides_its_box_on_the_sweep():
    scene = load_scene(EXAMPLE)
    assert scene.domain == "shelf" and len(scene.emulator_boxes()) == 2
    # the hidden box sits where wrist 2 is after a 0.35 rad base turn (forward kinematics)
    q = np.array(scene.q_start)
    q[0] += 0.35
    wrist = np.asarray(link_frames(ur10e(), jnp.asarray(q, jnp.float32)))[5, :3, 3]
    np.testing.assert_allclose(scene.emulator_obstacles[0]["center"], wrist, atol=2e-3)


def test_a_start_inside_a_known_box_is_refused(tmp_path):
    wrist = np.asarray(link_frames(ur10e(), jnp.asarray(load_scene(EXAMPLE).q_start, jnp.float32)))[5, :3, 3]
    path = _write(tmp_path, known=[{"center": wrist.tolist(), "half_extents": [0.05, 0.05, 0.05]}])
    with pytest.raises(SceneError, match="q_start collides with known box 0"):
        load_scene(path)


def test_out_of_range_goal_missing_field_and_bad_region_are_refused(tmp_path):
    with pytest.raises(SceneError, match="q_goal .* outside the joint limits"):
        load_scene(_write(tmp_path, q_goal=[0.0, -1.57, 3.5, -1.57, -1.57, 0.0]))
    with pytest.raises(SceneError, match="'q_start' must be 6 finite numbers"):
        load_scene(_write(tmp_path, q_start=[0.0, 1.0]))
    with pytest.raises(SceneError, match="unknown.lo .* must be below"):
        load_scene(_write(tmp_path, unknown={"lo": [0, 0, 1], "hi": [1, 1, 0.5]}))
    with pytest.raises(SceneError, match="does not exist"):
        load_scene(tmp_path / "nope.yaml")


def test_scene_file_of_a_sampled_scene_gives_that_scenes_task():
    # conf/scene/emulator_shelf_seed1.yaml was written from the shelf scene of seed 1: its known
    # boxes rasterized on the domain grid are that scene's known occupancy, voxel for voxel,
    # and its unknown region is the domain's.
    from blindjax.hardware.scene import scene_task
    from blindjax.world import scenes as scene_lib

    path = EXAMPLE.with_name("emulator_shelf_seed1.yaml")
    # The file predates the difficulty presets: seed 1 of the v1 distribution.
    sampled = scene_lib.sample_seeds("shelf", np.asarray([1], np.uint32), scene_lib.preset("shelf", "v1"))
    task, offset, shape = scene_task(load_scene(path), sampled.grid)
    assert (offset, shape) == (sampled.unknown_offset, sampled.unknown_shape)
    np.testing.assert_array_equal(np.asarray(task.known_dist[0]) == 0, np.asarray(sampled.known_occupancy[0]))
    np.testing.assert_allclose(np.asarray(task.q_start[0]), np.asarray(sampled.q_start[0]), atol=1e-4)


def test_malformed_yaml_names_the_file_and_line(tmp_path):
    path = tmp_path / "scene.yaml"
    path.write_text("domain: shelf\nq_start: [0.0, -1.57, 1.57\nq_goal: [0.6, -1.57, 1.57, -1.57, -1.57, 0.0]\n")
    with pytest.raises(SceneError, match=rf"^{path}:3:\d+: malformed YAML"):
        load_scene(path)


def test_the_tool_is_declared_and_a_misspelt_field_is_refused(tmp_path):
    from blindjax.robot.tool import Tool

    assert load_scene(EXAMPLE).tool == Tool()  # no `tool:`: a bare flange
    tool = {"payload_kg": 1.2, "cog": [0.0, 0.0, 0.05], "tcp": [0.0, 0.0, 0.15, 0.0, 0.0, 0.0]}
    assert load_scene(_write(tmp_path, tool=tool)).tool == Tool(1.2, (0.0, 0.0, 0.05), (0.0, 0.0, 0.15, 0, 0, 0))
    with pytest.raises(SceneError, match="'tools' is not a scene field"):
        load_scene(_write(tmp_path, tools=tool))  # would otherwise declare a bare flange
    with pytest.raises(SceneError, match="tool.mass is not a tool field"):
        load_scene(_write(tmp_path, tool={"mass": 1.0}))
    with pytest.raises(SceneError, match="tool.payload_kg"):
        load_scene(_write(tmp_path, tool={"payload_kg": -2.0}))


def test_the_scene_is_checked_against_the_backends_workspace_not_the_defaults(tmp_path):
    from blindjax.hardware.config import RTDEConfig

    load_scene(EXAMPLE)
    wrist_z = np.asarray(link_frames(ur10e(), jnp.asarray(load_scene(EXAMPLE).q_start, jnp.float32)))[1:, 2, 3].min()
    cell = RTDEConfig(workspace_lo=(-1.4, -1.4, float(wrist_z) + 0.01))  # a floor above a joint
    with pytest.raises(SceneError, match="q_start .* is refused: .*leaves the workspace"):
        load_scene(EXAMPLE, limits=cell)
