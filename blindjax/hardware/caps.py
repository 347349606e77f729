"""Hard caps of `backend=rtde`: maxima that no setting can raise.

`RTDEConfig` refuses a value beyond one of these before anything connects. They sit under
the UR10e's own limits and the controller's safety limits (PolyScope's joint, speed and force
limits stay on: these come on top of them, not instead).

JOINT_SPEED_MAX = 1.05 rad/s, JOINT_ACCEL_MAX = 1.4 rad/s²: UR's default MoveJ profile
  (PolyScope's 60 °/s and 80 °/s²; ur-rtde's moveJ defaults 1.05 and 1.4, FACTS.md), half the
  UR10e's slowest joint velocity limit (2.094 rad/s on J1–J2, FACTS.md). The paper states no
  joint speed (its ~29 s per plan–execute iteration, FACTS.md, implies slow motions);
  blindjax's default stays 0.3 rad/s and 1.0 rad/s² (`blindjax.robot.params`).
STOP_DECEL_MAX = 40 rad/s²: ur-rtde's own bound on a joint acceleration
  (UR_JOINT_ACCELERATION_MAX in rtde_control_interface.h); a stop must also brake at least as
  hard as the motion accelerates (`RTDEConfig.stop_decel >= joint_accel`).
WATCHDOG_MAX_S = 0.25 s, for both watchdogs (the client's gap between samples,
  `watchdog_s`, and the controller's gap between kicks, `controller_watchdog_s`): at the speed
  cap a joint travels at most 1.05 × 0.25 = 0.26 rad (15°) unwatched before its stop begins,
  at the default speed 0.075 rad (4°). WATCHDOG_MIN_S = 0.02 s: ten 500 Hz control periods,
  below which a healthy client could not keep the controller's watchdog fed.
"""

from __future__ import annotations

JOINT_SPEED_MAX = 1.05
JOINT_ACCEL_MAX = 1.4
STOP_DECEL_MAX = 40.0
WATCHDOG_MAX_S = 0.25
WATCHDOG_MIN_S = 0.02

__all__ = ["JOINT_ACCEL_MAX", "JOINT_SPEED_MAX", "STOP_DECEL_MAX", "WATCHDOG_MAX_S",
           "WATCHDOG_MIN_S"]
