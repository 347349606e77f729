"""backend=rtde / backend=replay compose through Hydra into their validated settings; the hard
caps refuse an unsafe setting before anything connects; a scene file goes in by path."""

import pytest
from hydra import compose, initialize_config_dir

from blindjax.errors import ConfigError
from blindjax.hardware import ReplayConfig, RTDEConfig, caps
from blindjax.hardware.scene import SceneError
from experiments.run import scene_arguments
from experiments.runner import config as C


def _spec(*overrides):
    with initialize_config_dir(str(C.CONFIG_DIR), version_base=None):
        return C.to_spec(compose("config", overrides=["~experiment", *overrides]), output_dir="/tmp/o")


def test_rtde_and_replay_compose_into_their_dataclasses():
    spec = _spec("backend=rtde", "backend.host=127.0.0.9", "backend.joint_speed=0.2", "contact=cpf")
    assert spec.backend.config == RTDEConfig(host="127.0.0.9", joint_speed=0.2)
    assert _spec("backend=replay", "backend.log=/some/trial").backend.config == ReplayConfig(log="/some/trial")


def test_unsafe_settings_are_refused_naming_the_field():
    with pytest.raises(ConfigError, match="joint_speed"):
        RTDEConfig(joint_speed=1.5)
    with pytest.raises(ConfigError, match="torque_signal"):
        RTDEConfig(torque_signal="actual_joint_torques")  # no such RTDE field
    with pytest.raises(ConfigError, match="threshold"):
        RTDEConfig(observer_threshold=(1.0, 1.0, 1.0, 1.0, 1.0, -1.0))


def test_robot_host_and_scene_reach_the_run_spec():
    spec = _spec("backend=rtde", "robot.host=127.0.0.5", "scene=emulator_shelf")
    assert spec.backend.config.host == "127.0.0.5"
    assert spec.scene["q_goal"] == [0.6, -1.57, 1.57, -1.57, -1.57, 0.0]  # the file's content
    assert _spec().scene is None
    with pytest.raises(ValueError, match="robot.host"):
        _spec("backend=geometric", "robot.host=127.0.0.5")


# the settings the issue found accepted, each past its cap
@pytest.mark.parametrize("override,field,cap", [
    ("backend.joint_speed=2.0", "joint_speed", caps.JOINT_SPEED_MAX),
    ("backend.joint_accel=100", "joint_accel", caps.JOINT_ACCEL_MAX),
    ("backend.stop_decel=1000", "stop_decel", caps.STOP_DECEL_MAX),
    ("backend.watchdog_s=30", "watchdog_s", caps.WATCHDOG_MAX_S),
    ("backend.controller_watchdog_s=1.0", "controller_watchdog_s", caps.WATCHDOG_MAX_S),
    ("backend.watchdog_s=0.001", "watchdog_s", caps.WATCHDOG_MIN_S),
])
def test_each_cap_is_refused_naming_the_field_and_its_maximum(override, field, cap):
    # composing the run spec is all that happens: the refusal comes before any connection
    with pytest.raises(ValueError, match=rf"backend\.{field}=.*{cap:g}"):
        _spec("backend=rtde", override)


def test_the_caps_are_not_settings():
    assert not {"max_joint_speed", "max_joint_accel"} & set(RTDEConfig.__dataclass_fields__)
    with pytest.raises(Exception, match="max_joint_speed"):
        _spec("backend=rtde", "backend.max_joint_speed=5")  # the old "cap" is no setting now
    # a stop brakes at least as hard as the motion accelerates
    with pytest.raises(ConfigError, match="stop_decel"):
        RTDEConfig(joint_accel=1.0, stop_decel=0.5)
    RTDEConfig(joint_speed=caps.JOINT_SPEED_MAX, joint_accel=caps.JOINT_ACCEL_MAX,
               stop_decel=caps.STOP_DECEL_MAX, watchdog_s=caps.WATCHDOG_MAX_S)  # the caps themselves


def test_a_scene_file_by_path_reaches_the_run_spec(tmp_path):
    example = C.CONFIG_DIR / "scene" / "emulator_shelf.yaml"
    (arg,) = scene_arguments([f"scene={example}"])
    assert arg == f"scene_file={example.resolve()}"
    spec = _spec("backend=rtde", arg)
    assert spec.scene["q_goal"] == [0.6, -1.57, 1.57, -1.57, -1.57, 0.0]
    assert spec.scene["name"] == str(example.resolve())
    assert scene_arguments(["scene=emulator_shelf", "n_scenes=1"]) == ["scene=emulator_shelf", "n_scenes=1"]
    broken = tmp_path / "broken.yaml"
    broken.write_text("domain: shelf\nq_start: [0.0, -1.57\nq_goal: [1, 2]\n")
    with pytest.raises(SceneError, match=rf"{broken}:\d+:\d+: malformed YAML"):
        scene_arguments([f"scene={broken}"])
    with pytest.raises(SceneError, match="does not exist"):
        scene_arguments([f"scene={tmp_path / 'nope.yaml'}"])
