# Diagnosis only, a bound (not a method): the scenes' true occupancy of the unknown region
# (blindjax.occupancy.truth). mode: interacted (the objects touched so far: what the learned
# models are trained to predict) or all (every object). experiment=table1 refuses it unless it is
# named on the command line (predictor=truth), and the tables render its rows apart, as bounds.
defaults:
  - truth_schema
  - _self_

name: truth
