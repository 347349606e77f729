# experiments.gen_data: training data for the occupancy predictors, from any domain's settings.
#   python -m experiments.gen_data domain=pipes n=20000            # the domain's defaults
#   python -m experiments.gen_data domain=shelf domain.preset=v1   # a named preset
#   python -m experiments.gen_data -m domain=pipes,shelf domain.max_blockers=4,6
# Keys: n, val, test, seed, batch, shard, out (experiments.runner.config.GEN_DATA_KEYS), how a
# sample's actions are drawn and its target (blindjax.training_data.DataConfig: min_actions,
# max_actions, edges, noise_rad, progress_min; label=interacted, the paper's touched objects, or
# label=all, every object: not the paper's) and the loop's contact-mark keys the maps follow
# (loop.contact_mark, loop.contact_mark_radius_m: the same keys as experiments.run's). The data
# goes to <out>/<domain>/; its manifest records the domain's full settings and the mark rule,
# which train checks and copies into the checkpoint (a job names a rule that differs).
defaults:
  - gen_data_config
  - domain: pipes
  - _self_

hydra:
  job_logging:
    loggers:
      absl: {level: WARNING}
      jax._src.xla_bridge: {level: WARNING}
      matplotlib: {level: WARNING}
  job:
    chdir: false
  run:
    dir: outputs/gen_data/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/gen_data/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
