# MJX physics backend: the UR10e and the scene's obstacles in MuJoCo MJX at 500 Hz, a
# computed-torque controller on the nominal model executing the path at a cautious speed,
# joint-torque noise and model error of the simulated arm, the momentum observer online; on a
# detection the arm stops, rests and retracts to the stopped edge's start.
# Settings, defaults and their reasons: blindjax.sim.MjxConfig (and robot.observer's
# ObserverConfig for gain/threshold); `python -m experiments.run --cfg job` prints them.
defaults:
  - mjx_schema
  - _self_

name: mjx
