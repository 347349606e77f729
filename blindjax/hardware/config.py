"""Settings of the hardware backends (`backend=rtde`, `backend=replay`), apart from the
backends themselves so that they can be registered and configured without importing ur-rtde.
The momentum observer's gains and thresholds default to `blindjax.robot.observer.ObserverConfig`'s."""

from __future__ import annotations

import dataclasses

from blindjax.errors import config_error
from blindjax.hardware import caps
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
    profile of every motion (cautious; at most `caps.JOINT_SPEED_MAX`/`JOINT_ACCEL_MAX`, hard
    caps no setting can raise). stop_decel: stopJ's rad/s² (in [joint_accel,
    caps.STOP_DECEL_MAX]). workspace_lo/hi: (3,) box in the base frame every joint origin
    (and the TCP) must stay in (m); max_reach: distance from the base axis (m); the default
    floor z = -0.72 m is the bottom of the domains' grid (the arm is mounted above the cabinet,
    as in the paper): set your cell's. check_samples: samples per edge for the workspace check.
    torque_signal: one of TORQUE_SIGNALS (`rtde_backend`'s docstring). observer_gain,
    observer_threshold: (6,) the momentum observer's K_O and thresholds. window: residual
    samples kept for the filter. watchdog_s: longest gap between two samples the client
    accepts during a motion; controller_watchdog_s: longest gap between two kicks of the
    controller's own watchdog before it stops the program (both in [caps.WATCHDOG_MIN_S,
    caps.WATCHDOG_MAX_S]). edge_timeout_s: longest time one motion (an edge, the brake, the
    retract) may take. settle_speed: |q̇| (rad/s) counted as rest. goal_tolerance: rad from a
    motion's end counted as arrived. log_dir: where each trial's signal log goes (one
    subdirectory per backend instance).
    """

    host: str = "127.0.0.1"
    joint_speed: float = params.JOINT_SPEED
    joint_accel: float = params.JOINT_ACCEL
    stop_decel: float = 4.0
    workspace_lo: tuple[float, float, float] = (-1.4, -1.4, -0.72)
    workspace_hi: tuple[float, float, float] = (1.4, 1.4, 1.6)
    max_reach: float = 1.35
    check_samples: int = 8
    torque_signal: str = "actual_current"
    observer_gain: tuple[float, ...] = _OBSERVER.gain
    observer_threshold: tuple[float, ...] = _OBSERVER.threshold
    window: int = 64
    watchdog_s: float = 0.1
    controller_watchdog_s: float = 0.2
    edge_timeout_s: float = 60.0
    settle_speed: float = 0.01
    goal_tolerance: float = 0.005
    log_dir: str = "rtde_logs"

    def __post_init__(self):
        _within("joint_speed", self.joint_speed, 0.0, caps.JOINT_SPEED_MAX, "rad/s",
                "caps.JOINT_SPEED_MAX, UR's default MoveJ speed")
        _within("joint_accel", self.joint_accel, 0.0, caps.JOINT_ACCEL_MAX, "rad/s²",
                "caps.JOINT_ACCEL_MAX, UR's default MoveJ acceleration")
        if not (isinstance(self.stop_decel, (int, float)) and
                self.joint_accel <= self.stop_decel <= caps.STOP_DECEL_MAX):
            raise config_error("stop_decel", self.stop_decel,
                               f"in [joint_accel={self.joint_accel}, {caps.STOP_DECEL_MAX}] rad/s² "
                               "(a stop brakes at least as hard as the motion accelerates; "
                               "caps.STOP_DECEL_MAX, ur-rtde's joint acceleration bound)")
        for name in ("watchdog_s", "controller_watchdog_s"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and
                    caps.WATCHDOG_MIN_S <= value <= caps.WATCHDOG_MAX_S):
                raise config_error(name, value, f"in [{caps.WATCHDOG_MIN_S}, {caps.WATCHDOG_MAX_S}] s "
                                   "(caps.WATCHDOG_MAX_S: 15° unwatched at the speed cap)")
        for name in ("max_reach", "edge_timeout_s", "settle_speed", "goal_tolerance"):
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


def _within(name: str, value, lo: float, hi: float, unit: str, source: str):
    """ConfigError unless lo < value <= hi (a number)."""
    if not (isinstance(value, (int, float)) and lo < value <= hi):
        raise config_error(name, value, f"in ({lo:g}, {hi:g}] {unit} ({source})")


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
