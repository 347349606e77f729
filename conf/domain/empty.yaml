# The cabinet and its valve with nothing inside: every trial should succeed at once. For fast
# tests and for checking a setup; not a domain of the paper.
defaults:
  - empty_schema
  - _self_

name: empty
