"""The free-space assumption (the classic baseline of planning in unknown terrain, e.g.
Koenig and Likhachev's D* Lite setting): unknown space is treated as free, only the voxels that
contacts marked are occupied, and the robot replans on every contact (the loop does).

An edge through a voxel whose estimate exceeds occupied_threshold is pruned; nothing else costs
more than its length. With predictor=none the estimate is the partial map, so only the contact
marks (1.0) exceed the threshold; unknown voxels (0.5) cost nothing. It is not complete: a
mislocalized mark can prune a free edge, as for Ŵ.
"""

from __future__ import annotations

import dataclasses

from blindjax.planning.costs import CostConfig, LatticePlanner, OccupancyUse, check_level


@dataclasses.dataclass(frozen=True)
class FreeSpaceConfig(CostConfig):
    """occupied_threshold: edges through voxels above it are pruned (one of
    `costs.OCCUPANCY_LEVELS`; 0.8 as Ŵ's, so contact marks prune and unknown space does not)."""

    occupied_threshold: float = 0.8

    def __post_init__(self):
        super().__post_init__()
        check_level(self, "occupied_threshold")


class FreeSpace(LatticePlanner):
    """`planner=freespace`."""

    name = "freespace"

    def __init__(self, grid, robot, config: FreeSpaceConfig = FreeSpaceConfig()):
        super().__init__(grid, robot, config)

    def occupancy(self, with_predictor: bool) -> OccupancyUse:
        return OccupancyUse(0.0, self.config.occupied_threshold)


__all__ = ["FreeSpace", "FreeSpaceConfig"]
