# CMAX (Vemula et al.): inflate the cost of state-action pairs near observed discrepancies;
# with a predictor, "CMAX + CNN/Diffusion" (c = c_dist + c_CMAX + beta * c_W).
defaults:
  - planner_schema
  - _self_

name: cmax
eps: 2.0               # WA* heuristic weight; as for CHS, so the planners compare on equal terms
cmax_delta: 3          # hypersphere radius in lattice cells, as in the CMAX reference (delta = 3)
cmax_penalty: 100.0    # inflated cost per unit distance at d = 1 cell (CMAX++ uses 100; 1e6 swamps float32)
beta: 1.0              # occupancy-penalty weight; bounded, it only biases the search
resolution_rad: null    # per-joint steps moving the fastest point ~1 voxel (blindjax.loop.default_resolution)
pop_batch: 64          # nodes popped and expanded per search step per scene (256+ on a GPU)
capacity: 65536        # node-table slots per scene (2^16); a full table ends the search
