# Geometric execution backend: moves along the planned path through the swept-volume voxel
# test, stops at the first colliding sample and reports the contact (the paper's simulation).
# Settings, defaults and their reasons: blindjax.sim.GeometricConfig (joint_speed, joint_accel,
# settle_s, n_samples); `python -m experiments.run --cfg job` prints them.
defaults:
  - geometric_schema
  - _self_

name: geometric
