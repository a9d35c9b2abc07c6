# The paper's configuration (§IV-B), for a GPU: full 700 × 400 images, 50 epochs, batch 16.
profile: paper
input_size: [700, 400]
epochs: 50
batch_size: 16
lr: 1.0e-4
weight_decay: 1.0e-4
flip_augment: false
device: auto
