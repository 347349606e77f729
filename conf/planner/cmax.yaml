# CMAX (Vemula et al.): inflate the cost of state-action pairs near observed discrepancies;
# with a predictor, "CMAX + CNN/Diffusion" (c = c_dist (1 + cmax_penalty / d + beta c_W)).
# Settings, defaults and their reasons: blindjax.planning.cmax.CMAXConfig (cmax_delta,
# cmax_penalty, beta).
defaults:
  - cmax_schema
  - _self_

name: cmax
