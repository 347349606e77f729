# The exhaustive contact posterior: every surface sample scored by the friction-cone likelihood
# (Σ fitted on the observer's free-motion residual), the refinements as soft weights, and the
# estimate that holds the most posterior mass within radius_m (4 cm: the paper's criterion).
# blindjax.contact.posterior.PosteriorConfig holds every default and its reason. Needs a
# backend with joint signals (backend=mjx).
defaults:
  - posterior_schema
  - _self_

name: posterior
