# No occupancy predictor: the planner sees only what contacts revealed (CHS, CMAX, "Ŵ (no pred)").
# The learned predictors (cnn, diffusion) register their options here once blindjax.occupancy
# ships them.
defaults:
  - none_schema
  - _self_

name: none
