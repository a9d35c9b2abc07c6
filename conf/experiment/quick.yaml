# @package _global_
# A few groups in seconds (tests, smoke runs): one collection per split, one line, 3 locations.
experiment: quick
n_shards: 2
design:
  train: {plates: [en01], collections: 1}
  validation: {plates: [zh03], collections: 1}
  test: {plates: [en04], collections: 1}
  lines: [1]
  locations_per_line: 3
