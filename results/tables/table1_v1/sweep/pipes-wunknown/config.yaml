domain:
  name: pipes
planner:
  name: wunknown
  eps: 2.0
  alpha: 10.0
  beta: 1.0
  cmax_delta: 3
  cmax_penalty: 100.0
  occupied_threshold: 0.8
  resolution_rad: null
  pop_batch: 256
  capacity: 524288
predictor:
  name: none
backend:
  name: geometric
  joint_speed: 0.3
  joint_accel: 1.0
  settle_s: 1.0
  contact_noise_m: 0.03
seed: 0
n_scenes: 200
batch_size: 100
devices: null
loop:
  max_iters: 20
  plan_timeout_s: 5.0
output_dir: ${hydra:runtime.output_dir}
