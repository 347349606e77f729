# experiments.train: train an occupancy predictor on a data set of experiments.gen_data.
#   python -m experiments.train predictor=cnn domain=pipes
#   python -m experiments.train -m predictor=cnn,diffusion domain=pipes,shelf
#   python -m experiments.train predictor=cnn out=results/checkpoints results=results  # ship it
# Keys: experiments.runner.config.TRAIN_KEYS (epochs, batch, lr, widths=[16,32,48,64], ...). The
# domain's settings come from the data's manifest; any domain.* given here must match them.
# The checkpoint goes to <out>/<predictor>/<domain>/ (default: this job's run directory).
defaults:
  - train_config
  - domain: pipes
  - predictor: cnn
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
    dir: outputs/train/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/train/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
