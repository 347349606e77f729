# CHS: collision hypothesis sets (Saund et al.); with a predictor, "CHS + CNN/Diffusion".
# Edge cost c = c_dist + alpha * c_CHS + beta * c_W, c_CHS = 1 / P(valid | kappa) (paper Eq. 5).
defaults:
  - planner_schema
  - _self_

name: chs
eps: 2.0               # WA* heuristic weight; the paper does not give it; 2 trades cost for speed
alpha: 100.0           # CHS weight; the paper sets alpha >> beta: CHS is sparse but reliable
beta: 1.0              # occupancy-penalty weight; bounded, it only biases the search
resolution_rad: 0.035  # lattice step (~2 deg); placeholder until planning fixes it
pop_batch: 256         # nodes popped and expanded per search step per scene (batched A*)
capacity: 65536        # node-table slots per scene (2^16); a full table ends the search
