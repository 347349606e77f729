# Ŵ_unknown: plan directly on the estimated occupancy, no CHS/CMAX ("Ŵ (no pred)", "Ŵ + CNN").
# Voxels with p > occupied_threshold are occupied and prune edges; c = c_dist + beta * c_W.
defaults:
  - planner_schema
  - _self_

name: wunknown
eps: 2.0                 # WA* heuristic weight; as for CHS, so the planners compare equally
occupied_threshold: 0.8  # paper: a voxel with estimated occupancy above 0.8 is occupied
beta: 1.0                # occupancy-penalty weight for the voxels below the threshold
resolution_rad: null    # per-joint steps moving the fastest point ~1 voxel (blindjax.loop.default_resolution)
pop_batch: 64          # nodes popped and expanded per search step per scene (256+ on a GPU)
capacity: 65536          # node-table slots per scene (2^16); a full table ends the search
