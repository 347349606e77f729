# Object retrieval from a cluttered shelf: 1-4 partitions and 6-12 household objects (paper Sec. V).
# How constrained a scene is (corridor clearance, straight insertions, blockers, counts):
# blindjax.world.scenes.ShelfConfig, whose defaults are the `paper` preset (calibrated against the
# paper's CHS row); `domain.preset=v1` is the distribution of results before those settings
# existed, and any knob (e.g. domain.clearance=0.02) overrides either.
defaults:
  - shelf_schema
  - _self_

name: shelf
