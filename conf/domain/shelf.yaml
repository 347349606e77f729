# Object retrieval from a cluttered shelf: 1-4 partitions and 6-12 household objects (paper Sec. V).
defaults:
  - domain_schema
  - _self_

name: shelf
