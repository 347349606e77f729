# experiments.contact_eval: how well contacts are localized, with no ground truth in any
# estimator's input, on one domain's contacts (the `domain` group of experiments.run).
#   python -m experiments.contact_eval domain=pipes                      # the loop's contacts
#   python -m experiments.contact_eval -m domain=pipes,shelf domain.preset=v1 contacts=50
#   python -m experiments.contact_eval source=uniform contacts=600        # no domain: uniform links
#   python -m experiments.contact_eval source=mjx contacts=300 batch=200 'variants=[none,all]'
# Keys: experiments.runner.config.CONTACT_EVAL_KEYS. The JSON and its figure go to `out` (default:
# this job's run directory).
defaults:
  - contact_eval_config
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
    dir: outputs/contact_eval/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/contact_eval/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
