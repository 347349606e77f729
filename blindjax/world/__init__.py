"""Voxel grids, obstacle primitives, distance fields and robot swept volumes."""

from blindjax.world.distance import NO_OBSTACLE, distance_field, squared_index_distance
from blindjax.world.grid import VOXEL_SIZE, VoxelGrid, check_grid, crop, paste, region_slices
from blindjax.world.primitives import (
    BOX,
    CAPSULE,
    CYLINDER,
    Primitives,
    box,
    capsule,
    check_primitives,
    concat,
    cylinder,
    empty,
    pad,
    rasterize,
    signed_distance,
)
from blindjax.world.swept import (
    certified_free,
    edge_collision,
    free_of_spheres,
    lever_arms,
    link_voxels,
    n_samples,
    robot_voxels,
    sphere_count,
    sphere_voxels,
    spheres_hit,
    spheres_hit_fields,
    swept_count,
    swept_margin,
    swept_volume,
)

__all__ = [
    "BOX", "CAPSULE", "CYLINDER", "NO_OBSTACLE", "VOXEL_SIZE", "Primitives", "VoxelGrid", "box",
    "capsule", "certified_free", "check_grid", "check_primitives", "concat", "crop", "cylinder",
    "distance_field", "paste", "region_slices",
    "edge_collision", "empty", "free_of_spheres", "lever_arms", "link_voxels", "n_samples", "pad", "rasterize", "robot_voxels",
    "signed_distance", "sphere_count", "sphere_voxels", "spheres_hit", "spheres_hit_fields",
    "squared_index_distance",
    "swept_count", "swept_margin", "swept_volume",
]
