# An rtde trial re-run offline from its Parquet signal log: backend=replay backend.log=PATH
# (the trial's log directory). The observer re-runs on the raw q, q̇, τ; the planner must plan
# the trial's paths again (same seed and settings). Settings: blindjax.hardware.ReplayConfig.
defaults:
  - replay_schema
  - _self_

name: replay
