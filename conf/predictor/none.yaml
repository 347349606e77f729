# No occupancy predictor: the planner sees only what contacts revealed (CHS, CMAX, "Ŵ (no pred)").
# The learned ones are the sibling options cnn and diffusion.
defaults:
  - none_schema
  - _self_

name: none
