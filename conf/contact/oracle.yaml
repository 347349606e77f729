# The paper's simulated contact estimate: the true contact point + N(0, noise_m^2) per axis,
# projected to the robot's surface. Simulation only (it reads the execution's ground truth).
# Settings: blindjax.contact.OracleConfig (noise_m, default 0.03 m as in the paper).
defaults:
  - oracle_schema
  - _self_

name: oracle
