# Valve manipulation under a sink cabinet: 5-12 random pipe segments in the cabinet (paper Sec. V).
defaults:
  - domain_schema
  - _self_

name: pipes
