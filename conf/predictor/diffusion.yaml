# The paper's diffusion predictor: guided DPM-Solver++(2M), RePaint re-imposition, the mean of
# n_samples samples (blindjax.occupancy.learned.DiffusionPredictorConfig: n_samples, steps,
# guidance, chunk). checkpoint: null loads results/checkpoints/diffusion/<domain>.
defaults:
  - diffusion_schema
  - _self_

name: diffusion
