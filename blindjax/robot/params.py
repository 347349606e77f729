"""UR10e parameters: UR's official DH table, inertial data, limits and collision capsules.

Sources are listed in ../shared/FACTS.md. Every frame is a DH link frame: link i (1..6) is
attached to DH frame i; link 0 is the static base (frame 0 = the controller's `base`).
"""

from __future__ import annotations

import numpy as np

PI = np.pi

DH_A = np.array([0.0, -0.6127, -0.57155, 0.0, 0.0, 0.0])
DH_D = np.array([0.1807, 0.0, 0.0, 0.17415, 0.11985, 0.11655])
DH_ALPHA = np.array([PI / 2, 0.0, 0.0, PI / 2, -PI / 2, 0.0])

MASS = np.array([7.369, 13.051, 3.989, 2.1, 1.98, 0.615])
# Centre of mass of link i in DH frame i. UR does not publish link 6's; we use the flange disk's.
COM = np.array([
    [0.021, 0.0, 0.027],
    [0.38, 0.0, 0.158],
    [0.24, 0.0, 0.068],
    [0.0, 0.007, 0.018],
    [0.0, 0.007, 0.018],
    [0.0, 0.0, -0.02],
])
# Diagonal inertias about the CoM, axes of DH frame i. Upper arm and forearm are MuJoCo
# Menagerie's values with the long axis mapped to DH x; the others are Menagerie's magnitudes.
INERTIA = np.array([
    [0.0314743, 0.0218756, 0.0314743],
    [0.0363656, 0.423074, 0.423074],
    [0.0108844, 0.111067, 0.111067],
    [0.0051108, 0.0051108, 0.0055125],
    [0.0051108, 0.0051108, 0.0055125],
    [0.000526462, 0.000526462, 0.000568125],
])

Q_MIN = np.array([-2 * PI, -2 * PI, -PI, -2 * PI, -2 * PI, -2 * PI])
Q_MAX = -Q_MIN
V_MAX = np.array([2.094, 2.094, 3.142, 3.142, 3.142, 3.142])
EFFORT = np.array([330.0, 330.0, 150.0, 56.0, 56.0, 56.0])

# Collision capsules (link, p0, p1, radius), radii from MuJoCo Menagerie's collision model.
# The 0.176 / 0.039 offsets along the joint axes are UR10e's shoulder (0.176) and elbow
# (-0.137) offsets; with the wrist-1 offset (0.135) they sum to DH d4 = 0.17415.
CAPSULES = (
    (0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.10), 0.078),            # base
    (1, (0.0, 0.0, -0.02), (0.0, 0.0, 0.176), 0.078),         # shoulder, J2 housing
    (2, (0.6127, 0.0, 0.176), (0.0, 0.0, 0.176), 0.060),      # upper arm tube
    (2, (0.6127, 0.0, 0.11), (0.6127, 0.0, 0.23), 0.078),     # upper arm, shoulder end
    (3, (0.57155, 0.0, 0.176), (0.57155, 0.0, 0.039), 0.058), # elbow housing
    (3, (0.57155, 0.0, 0.039), (0.0, 0.0, 0.039), 0.043),     # forearm tube
    (3, (0.0, 0.0, 0.02), (0.0, 0.0, 0.12), 0.050),           # wrist-1 housing
    (4, (0.0, 0.0, -0.045), (0.0, 0.0, 0.075), 0.046),        # wrist 1 (J5 housing)
    (5, (0.0, 0.0, -0.045), (0.0, 0.0, 0.07), 0.046),         # wrist 2 (J6 housing)
    (6, (0.0, 0.0, -0.035), (0.0, 0.0, 0.0), 0.045),          # wrist 3 / flange
)

SPHERE_EXCESS = 0.008  # sphere radius over its capsule's radius (the issue allows <= 1 cm)
SURFACE_SPACING = 0.018  # target spacing of surface points (m): gives > 2000 points

# Sensing and motion defaults every backend, the emulator and the estimators share.
TORQUE_NOISE_NM = (0.5, 0.5, 0.5, 0.13, 0.13, 0.13)
"""σ (Nm) of the joint-torque noise per joint (FACTS.md: a public 100 Hz UR10e log)."""
JOINT_SPEED = 0.3
"""rad/s of every executed motion (the paper's cautious reaching speed)."""
JOINT_ACCEL = 1.0
"""rad/s² of every executed motion's trapezoidal profile."""
