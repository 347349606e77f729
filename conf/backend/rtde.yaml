# A real UR10e (or the loopback emulator) through ur-rtde: one scene at a time, each edge a
# moveJ at a cautious speed, the momentum observer online at 500 Hz, stopJ on detection, the
# residual window kept for contact=cpf, retract to the edge's start; limits refused before any
# command; faults stop the arm and end the trial. Needs `pip install 'blindjax[hardware]'`.
# Settings, defaults and their reasons: blindjax.hardware.RTDEConfig (host, joint_speed,
# workspace_lo/hi, torque_signal, watchdog_s, log_dir, ...); README "Running on a real arm".
defaults:
  - rtde_schema
  - _self_

name: rtde
