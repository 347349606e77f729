# The paper's CNN predictor: a 3D U-Net with deformable sampling (blindjax.occupancy.learned).
# checkpoint: null loads results/checkpoints/cnn/<domain>; predictor.checkpoint=PATH another.
defaults:
  - cnn_schema
  - _self_

name: cnn
