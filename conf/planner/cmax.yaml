# CMAX (Vemula et al.): inflate the cost of state-action pairs near observed discrepancies;
# with a predictor, "CMAX + CNN/Diffusion" (c = c_dist + c_CMAX + beta * c_W).
defaults:
  - planner_schema
  - _self_

name: cmax
eps: 2.0               # WA* heuristic weight; as for CHS, so the planners compare on equal terms
cmax_delta: 3          # hypersphere radius in lattice cells, as in the CMAX reference (delta = 3)
cmax_penalty: 1e3      # inflated cost; the reference's 1e6 swamps float32 path costs (~1)
beta: 1.0              # occupancy-penalty weight; bounded, it only biases the search
resolution_rad: 0.035  # lattice step (~2 deg); placeholder until planning fixes it
pop_batch: 256         # nodes popped and expanded per search step per scene (batched A*)
capacity: 65536        # node-table slots per scene (2^16); a full table ends the search
