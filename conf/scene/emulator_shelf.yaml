# A dry-run scene for the controller emulator (blindjax.hardware.scene documents the fields).
# Base frame of the robot, metres and radians. The arm starts folded, its wrist about 0.8 m
# up, and turns its base by 0.6 rad to the goal; a shelf board
# sits below that sweep, and the emulator hides one box in the unknown region on the way.
domain: shelf
known:
  - {center: [-0.55, -0.20, 0.40], half_extents: [0.30, 0.40, 0.01]}   # shelf board
unknown: {lo: [-0.90, -0.70, 0.42], hi: [-0.20, 0.10, 1.10]}
q_start: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
q_goal: [0.6, -1.57, 1.57, -1.57, -1.57, 0.0]
emulator_obstacles:
  - {center: [-0.590, -0.401, 0.793], half_extents: [0.05, 0.05, 0.05]}   # wrist 2 at a 0.35 rad turn
