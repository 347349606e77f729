# CHS: collision hypothesis sets (Saund et al.); with a predictor, "CHS + CNN/Diffusion".
# c = c_dist (1 + alpha c_CHS + beta c_W), c_CHS = 1/P(valid | kappa) - 1 (paper Eq. 5, per unit
# of joint distance); beta applies only with a predictor (vanilla CHS ignores the map).
# Settings, defaults and their reasons: blindjax.planning.chs.CHSConfig.
defaults:
  - chs_schema
  - _self_

name: chs
