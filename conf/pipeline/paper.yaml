# @package _global_
# Full scale: the paper's design, the paper's training (700 × 400, 50 epochs, batch 16; CUDA when
# available), every strategy on all online plates, depth maps in the collection recordings.
defaults:
  - /train@train.train: paper   # exactly braille-train's train=paper (conf/train/paper.yaml)
profile: paper
collect:
  n_shards: 8
  record: true
  record_depth: true
read:
  strategies: [single, retry, position, full, oracle]
