# Ŵ_unknown: plan directly on the estimated occupancy, no CHS/CMAX ("Ŵ (no pred)", "Ŵ + CNN").
# Voxels above occupied_threshold (paper: 0.8) are occupied and prune edges; c = c_dist (1 +
# beta c_W) below it. Settings: blindjax.planning.wunknown.WUnknownConfig.
defaults:
  - wunknown_schema
  - _self_

name: wunknown
