# The shelf domain's scene of seed 1 (domain.preset=v1, the distribution before the presets)
# as a real scene file, for an end-to-end dry run against the
# emulator (python -m experiments.run ~experiment backend=rtde robot.host=127.0.0.1
# scene=conf/scene/emulator_shelf_seed1.yaml contact=cpf). Base frame, metres and radians.
# known: the cabinet's walls and floor; unknown: the domain's unknown region; emulator_obstacles:
# the shelf's contents (partition, cans, bottle, books, target) as axis-aligned bounding boxes.
domain: shelf
known:
- center: [1.09, 0.0, -0.28]
  half_extents: [0.009, 0.419, 0.339]
- center: [0.84, -0.41, -0.28]
  half_extents: [0.259, 0.009, 0.339]
- center: [0.84, 0.41, -0.28]
  half_extents: [0.259, 0.009, 0.339]
- center: [0.84, 0.0, -0.61]
  half_extents: [0.259, 0.419, 0.009]
- center: [0.84, 0.0, 0.05]
  half_extents: [0.259, 0.419, 0.009]
- center: [0.59, 0.0, -0.6595]
  half_extents: [0.009, 0.419, 0.0405]
- center: [0.54, 0.0, -0.709]
  half_extents: [0.64, 0.64, 0.009]
unknown:
  lo: [0.6, -0.4, -0.6]
  hi: [1.08, 0.4, 0.04]
q_start: [3.3862, 1.8375, -2.2256, 0.3881, 1.8154, -2.63]
q_goal: [2.9306, 1.242, -1.291, 0.0491, 1.3598, -2.63]
emulator_obstacles:
- center: [0.8497, 0.1966, -0.28]
  half_extents: [0.2403, 0.009, 0.33]
- center: [0.6546, 0.1782, -0.5246]
  half_extents: [0.0354, 0.0354, 0.1108]
- center: [0.9116, -0.1911, -0.5589]
  half_extents: [0.1084, 0.1124, 0.0411]
- center: [0.8991, 0.2459, -0.5536]
  half_extents: [0.0358, 0.0358, 0.0822]
- center: [0.7385, -0.2863, -0.4916]
  half_extents: [0.0316, 0.0316, 0.1084]
- center: [0.8525, 0.3209, -0.4892]
  half_extents: [0.1042, 0.0308, 0.1108]
- center: [0.9811, 0.1531, -0.4684]
  half_extents: [0.0969, 0.0262, 0.1316]
- center: [0.722, 0.2932, -0.5126]
  half_extents: [0.0929, 0.0327, 0.0874]
- center: [1.0328, 0.0093, -0.5307]
  half_extents: [0.0382, 0.0442, 0.0703]
