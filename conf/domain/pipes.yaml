# Valve manipulation under a sink cabinet: 5-12 random pipe segments in the cabinet (paper Sec. V).
# How constrained a scene is (corridor clearance, straight insertions, blockers, counts):
# blindjax.world.scenes.PipesConfig, whose defaults are the `paper` preset (calibrated against the
# paper's CHS row); `domain.preset=v1` is the distribution of results before those settings
# existed, and any knob (e.g. domain.clearance=0.02) overrides either.
defaults:
  - pipes_schema
  - _self_

name: pipes
