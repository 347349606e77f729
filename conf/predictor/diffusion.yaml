# Diffusion occupancy predictor, DPM-Solver++ sampling, 50 samples averaged (paper Sec. IV-B;
# ~20 s per prediction there). Selectable, but the runner reports "not available yet" until
# blindjax.occupancy ships it.
defaults:
  - predictor_schema
  - _self_

name: diffusion
