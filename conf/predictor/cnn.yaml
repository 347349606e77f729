# 3D U-Net occupancy predictor (paper Sec. IV-B; ~0.3 s per prediction there).
# Selectable, but the runner reports "not available yet" until blindjax.occupancy ships it.
defaults:
  - predictor_schema
  - _self_

name: cnn
