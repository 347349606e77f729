# The free-space assumption (the classic baseline): unknown space is free, only the voxels that
# contacts marked are occupied (they prune edges), replan on every contact.
# Settings: blindjax.planning.freespace.FreeSpaceConfig.
defaults:
  - freespace_schema
  - _self_

name: freespace
