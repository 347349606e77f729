"""Settings of the hardware backends (`backend=rtde`, `backend=replay`), apart from the
backends themselves so that they can be registered and configured without importing ur-rtde.
The momentum observer's gains and thresholds default to `blindjax.robot.observer.ObserverConfig`'s."""

from __future__ import annotations

import dataclasses

from blindjax.errors import config_error
from blindjax.robot import params
from blindjax.robot.observer import ObserverConfig

_OBSERVER = ObserverConfig()

TORQUE_SIGNALS = ("actual_current", "actual_current_as_torque", "target_moment")
MAX_HELD_SAMPLES = 4
"""Samples the client may miss and the observer hold (its integral at the controller's dt).
A longer gap restarts the observer at the next sample: holding a moving arm's sample over
tens of ms integrates a momentum error that fired false detections (measured in a loop run
against the emulator on the contended 2-core CPU, 1461 samples missed in 5 executions)."""


@dataclasses.dataclass(frozen=True)
class RTDEConfig:
    """host: the controller's address. joint_speed (rad/s), joint_accel (rad/s²): the moveJ
    profile (cautious; refused above max_joint_speed or the UR10e's limits). workspace_lo/hi:
    (3,) box in the base frame every joint origin must stay in (m); max_reach: distance from
    the base axis (m); the default floor z = -0.72 m is the bottom of the domains' grid (the
    arm is mounted above the cabinet, as in the paper): set your cell's. check_samples: samples per edge for the workspace check.
    torque_signal: one of TORQUE_SIGNALS (`rtde_backend`'s docstring). observer_gain,
    observer_threshold: (6,) the momentum observer's K_O and thresholds.
    window: residual samples kept for the filter. watchdog_s: longest gap between samples.
    edge_timeout_s: longest time one edge may take. settle_speed: |q̇| (rad/s) counted as rest.
    goal_tolerance: rad from an edge's end counted as arrived. log_dir: where each trial's
    signal log goes (one subdirectory per backend instance). stop_decel: stopJ's rad/s².
    """

    host: str = "127.0.0.1"
    joint_speed: float = params.JOINT_SPEED
    joint_accel: float = params.JOINT_ACCEL
    max_joint_speed: float = 1.0
    workspace_lo: tuple[float, float, float] = (-1.4, -1.4, -0.72)
    workspace_hi: tuple[float, float, float] = (1.4, 1.4, 1.6)
    max_reach: float = 1.35
    check_samples: int = 8
    torque_signal: str = "actual_current"
    observer_gain: tuple[float, ...] = _OBSERVER.gain
    observer_threshold: tuple[float, ...] = _OBSERVER.threshold
    window: int = 64
    watchdog_s: float = 0.1
    edge_timeout_s: float = 60.0
    settle_speed: float = 0.01
    goal_tolerance: float = 0.005
    log_dir: str = "rtde_logs"
    stop_decel: float = 4.0

    def __post_init__(self):
        if not 0 < self.joint_speed <= self.max_joint_speed:
            raise config_error("joint_speed", self.joint_speed, f"in (0, max_joint_speed={self.max_joint_speed}]")
        for name in ("joint_accel", "max_reach", "watchdog_s", "edge_timeout_s", "settle_speed",
                     "goal_tolerance", "stop_decel"):
            if not getattr(self, name) > 0:
                raise config_error(name, getattr(self, name), "> 0")
        if len(self.workspace_lo) != 3 or len(self.workspace_hi) != 3 or not all(
                lo < hi for lo, hi in zip(self.workspace_lo, self.workspace_hi)):
            raise config_error("workspace_lo/hi", (self.workspace_lo, self.workspace_hi),
                               "3 numbers each with lo < hi")
        if self.torque_signal not in TORQUE_SIGNALS:
            raise config_error("torque_signal", self.torque_signal, f"one of {', '.join(TORQUE_SIGNALS)}")
        if self.check_samples < 2 or self.window < 2:
            raise config_error("check_samples/window", (self.check_samples, self.window), ">= 2")
        observer_config(self)  # validates the gains and thresholds



@dataclasses.dataclass(frozen=True)
class ReplayConfig:
    """log: a trial's signal-log directory (`RTDEBackend.log_dir`). observer_gain,
    observer_threshold: the observer re-run on the logged q, q̇, τ. window: residual samples
    kept."""

    log: str = ""
    observer_gain: tuple[float, ...] = _OBSERVER.gain
    observer_threshold: tuple[float, ...] = _OBSERVER.threshold
    window: int = 64

    def __post_init__(self):
        if self.window < 2:
            raise config_error("window", self.window, ">= 2")
        observer_config(self)


def observer_config(config, dt: float = 0.002):
    """The `ObserverConfig` of an RTDEConfig / ReplayConfig (dt: the controller's 500 Hz)."""
    return ObserverConfig(gain=tuple(config.observer_gain),
                          threshold=tuple(config.observer_threshold), dt=dt)


__all__ = ["MAX_HELD_SAMPLES", "RTDEConfig", "ReplayConfig", "TORQUE_SIGNALS", "observer_config"]
