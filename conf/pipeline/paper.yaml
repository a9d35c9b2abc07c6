# @package _global_
# Full scale: the paper's design, the paper's training (700 × 400, 50 epochs, batch 16; CUDA when
# available), every strategy on all online plates, depth maps in the collection recordings.
profile: paper
collect:
  n_shards: 8
  record: true
  record_depth: true
train:
  train: {profile: paper, input_size: [700, 400], epochs: 50, batch_size: 16, device: auto}
read:
  strategies: [single, retry, position, full, oracle]
