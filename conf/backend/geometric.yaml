# Geometric execution backend: moves along the planned path through the swept-volume voxel
# test, stops at the first colliding sample and reports a noisy contact (the paper's simulation).
defaults:
  - backend_schema
  - _self_

name: geometric
joint_speed: 0.3       # rad/s, cruise speed of every joint; cautious, as blind motion needs
joint_accel: 1.0       # rad/s^2, trapezoidal profile ramps; gentle for contact with the unknown
settle_s: 1.0          # s added per execution for stopping/settling after a move or a contact
contact_noise_m: 0.03  # m, std per axis of the simulated contact estimate (paper: N(0, 3 cm^2))
