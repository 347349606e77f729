domain:
  name: shelf
  preset: null
  source: null
  clearance: null
  clearance_from_link: null
  direct_probability: null
  entry_offset: null
  min_partitions: null
  max_partitions: null
  min_objects: null
  max_objects: null
  max_blockers: null
  blocker_points: null
  partition_gap: null
  object_gap: null
  partition_candidates: null
  object_candidates: null
planner:
  name: chs
  n_samples: 4
  alpha: 10.0
  beta: 3.0
  count_samples: 2
  count_near: 16
predictor:
  name: cnn
  checkpoint: null
  autotune_level: 4
backend:
  name: geometric
  joint_speed: 0.3
  joint_accel: 1.0
  settle_s: 1.0
  n_samples: 4
  timing: paper
  paper_iteration_s: 29.3
contact:
  name: oracle
  noise_m: 0.03
seed: 0
n_scenes: 24
batch_size: 8
devices: null
loop:
  max_iters: 20
  n_kappa: 20
  kappa_capacity: 128
  resolution: null
  contact_mark: estimate
  contact_mark_radius_m: 0.03
  first_link: 'true'
  eps: 2.0
  pop_batch: 64
  capacity: 524288
  path_max: 512
  plan_timeout_s: 900.0
  plan_max_expansions: 40000
  compact_to: 8
output_dir: ${hydra:runtime.output_dir}
scene: null
scene_file: null
robot:
  host: null
