# @package _global_
# The paper's data design (1,040 offline groups) and all five strategies on the 10 online plates,
# with the CPU training profile (224 × 128, 6 epochs, mirror augmentation, cosine learning rate).
defaults:
  - /train@train.train: cpu   # exactly braille-train's train=cpu (conf/train/cpu.yaml), never a copy of it
profile: default
collect:
  n_shards: 4
  record: true
read:
  strategies: [single, retry, position, full, oracle]
