# @package _global_
# The paper's design at full scale with richer recordings (depth maps in the .rrd) and 8 shards for
# cluster launchers (hydra/launcher=submitit_slurm).
experiment: paper
n_shards: 8
record_depth: true
design:
  train: {plates: [en01, en02, zh01, zh02], collections: 3}
  validation: {plates: [en03, zh03], collections: 3}
  test: {plates: [en04, en05, zh04, zh05], collections: 2}
  lines: [0, 1, 2, 3]
  locations_per_line: 10
