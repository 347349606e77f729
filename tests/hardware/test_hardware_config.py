"""backend=rtde / backend=replay compose through Hydra into their validated settings."""

import pytest
from hydra import compose, initialize_config_dir

from blindjax.errors import ConfigError
from blindjax.hardware import ReplayConfig, RTDEConfig
from experiments import config as C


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
