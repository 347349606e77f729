# No occupancy predictor: the planner sees only what contacts revealed (CHS, CMAX, "Ŵ (no pred)").
defaults:
  - predictor_schema
  - _self_

name: none
