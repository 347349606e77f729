# experiments.scene_stats: what a domain's scene distribution looks like (fill, blocking,
# clearance, Ŵ's first plan), from the same `domain` group as experiments.run.
#   python -m experiments.scene_stats domain=pipes                       # the domain's defaults
#   python -m experiments.scene_stats domain=shelf domain.preset=v1 scenes=100 plan_timeout_s=5
#   python -m experiments.scene_stats -m domain=pipes,shelf domain.max_blockers=4,8 plan=false
# Keys: experiments.runner.config.SCENE_STATS_KEYS. The JSON and its figure go to `out` (default:
# this job's run directory).
defaults:
  - scene_stats_config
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
    dir: outputs/scene_stats/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/scene_stats/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
