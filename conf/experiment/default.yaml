# @package _global_
# The paper's offline data design (1,040 groups): train 4 plates × 3 collections, validation 2 × 3,
# test 4 × 2, 10 locations on each of 4 lines per collection, every collection a new placement.
experiment: default
n_shards: 4
design:
  train: {plates: [en01, en02, zh01, zh02], collections: 3}
  validation: {plates: [en03, zh03], collections: 3}
  test: {plates: [en04, en05, zh04, zh05], collections: 2}
  lines: [0, 1, 2, 3]
  locations_per_line: 10
