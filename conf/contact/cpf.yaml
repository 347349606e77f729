# The contact particle filter on the momentum observer's residual (the paper's real-robot
# localizer; blindjax.contact.CPFConfig holds every default and its reason). Needs a backend
# with joint signals (backend=mjx); with backend=geometric it stops at the first localization.
#   n_particles: 250 (the paper's real-world runs); iterations: filter updates per contact
#   mu, n_rays: the friction pyramid (Manuelli: 0.4, 4 rays); residual_std: Σ per joint (Nm)
#   estimate: elite (default, measured better) | cluster (the paper's heaviest-cluster centroid)
#   admissible, unexplored, link_estimator: the paper's three refinements, each switchable;
#   link_estimator_checkpoint: "" = results/checkpoints/link_estimator (shipped)
defaults:
  - cpf_schema
  - _self_

name: cpf
