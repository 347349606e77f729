"""Ŵ_unknown: plan directly on the estimated occupancy map, no CHS, no CMAX ("Ŵ (no pred)",
"Ŵ + CNN/Diffusion").

A voxel whose estimate exceeds occupied_threshold (paper: 0.8) is occupied and prunes every edge
through it; below it the edge pays beta c_W. The map is the partial map (contact marks 1, swept
space 0, the rest 0.5) or a predictor's extrapolation of it, so the planner is not complete: a
mislocalized mark can prune a free edge.
"""

from __future__ import annotations

import dataclasses

from blindjax.planning.costs import (
    CostConfig,
    LatticePlanner,
    OccupancyUse,
    check_level,
    check_nonnegative,
)


@dataclasses.dataclass(frozen=True)
class WUnknownConfig(CostConfig):
    """beta: weight of c_W (always applied). occupied_threshold: Ŵ prunes edges through voxels
    above it (paper: 0.8; one of `costs.OCCUPANCY_LEVELS`)."""

    beta: float = 1.0
    occupied_threshold: float = 0.8

    def __post_init__(self):
        super().__post_init__()
        check_nonnegative(self, "beta")
        check_level(self, "occupied_threshold")


class WUnknown(LatticePlanner):
    """`planner=wunknown`."""

    name = "wunknown"

    def __init__(self, grid, robot, config: WUnknownConfig = WUnknownConfig()):
        super().__init__(grid, robot, config)

    def occupancy(self, with_predictor: bool) -> OccupancyUse:
        return OccupancyUse(self.config.beta, self.config.occupied_threshold)


__all__ = ["WUnknown", "WUnknownConfig"]
