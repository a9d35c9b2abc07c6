# @package _global_
# The paper's data design (1,040 offline groups) and all five strategies on the 10 online plates,
# with the CPU training profile (224 × 128, 6 epochs, mirror augmentation, cosine learning rate).
profile: default
collect:
  n_shards: 4
  record: true
train:
  train: {profile: cpu, input_size: [224, 128], epochs: 6, batch_size: 16, flip_augment: true, lr: 2.0e-4,
          schedule: cosine}
read:
  strategies: [single, retry, position, full, oracle]
