# @package _global_
# A smoke run in minutes: 9 offline groups, one short training epoch, one line of two online plates.
profile: quick
plate_ids: [en01, en06]
collect:
  n_shards: 2
  record: false
  design:
    train: {plates: [en01], collections: 1}
    validation: {plates: [zh03], collections: 1}
    test: {plates: [en04], collections: 1}
    lines: [1]
    locations_per_line: 3
train:
  record: false
  train: {profile: quick, input_size: [112, 64], epochs: 1, batch_size: 4, pretrained: null, flip_augment: true,
          schedule: cosine, expected_grid: true, quality_dots: true, aux_pose: 2.0}
read:
  plates: [en06]
  lines: [0]
  strategies: [single, retry, position, full, oracle]
  record: false
  decode:
    fit_plates: [en03]             # one validation plate: only the English lexicon is built
decode:
  eval: {plates: [en06], true_cell_plates: [en06], accuracies: [0.886, 1.0], samples: 1, jobs: 1}
