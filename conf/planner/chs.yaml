# CHS: collision hypothesis sets (Saund et al.); with a predictor, "CHS + CNN/Diffusion".
# Edge cost c = c_dist * (1 + alpha * c_CHS + beta * c_W), c_CHS = 1/P(valid | kappa) - 1 (paper Eq. 5,
# per unit of joint distance; beta applies only with a predictor: vanilla CHS ignores the map).
defaults:
  - planner_schema
  - _self_

name: chs
eps: 2.0               # WA* heuristic weight; the paper does not give it; 2 trades cost for speed
alpha: 10.0            # CHS weight (UM-ARM-Lab uses 10); alpha >> beta as in the paper
beta: 1.0              # occupancy-penalty weight; bounded, it only biases the search
resolution_rad: null    # per-joint steps moving the fastest point ~1 voxel (blindjax.loop.default_resolution)
pop_batch: 64          # nodes popped and expanded per search step per scene (256+ on a GPU)
capacity: 65536        # node-table slots per scene (2^16); a full table ends the search
