"""The UR10e: parameters, kinematics, Jacobians, collision spheres, surface points, MJCF."""

from blindjax.robot.ik import ik_candidates, solve_ik
from blindjax.robot.kinematics import (
    check_q,
    flange_pose,
    link_frames,
    link_spheres,
    point_jacobian,
    surface_points,
    transform_points,
)
from blindjax.robot.model import Robot, ur10e

__all__ = [
    "Robot", "ur10e", "link_frames", "flange_pose", "point_jacobian", "link_spheres",
    "surface_points", "transform_points", "check_q", "ik_candidates", "solve_ik",
]
