# CPU default: reduced input (224 × 128, ≈ 0.1 s per image per step on 2 cores) and a short schedule.
profile: cpu
input_size: [224, 128]
epochs: 6
batch_size: 16
lr: 3.0e-4             # peak of the cosine schedule (random init; the paper fine-tunes at 1e-4; 2e-4 until issue 16's
                       # seeds: validation loss lower on 3 of 3, docs/results.md)
schedule: cosine
weight_decay: 1.0e-4
flip_augment: true   # random init on ~1,000 groups overfits: mirrored images with mirrored corrections (learn.data)
channels_last: true  # channels-last layout: 1.18x images/s on the 2.0 GHz Xeon, 1.25-1.8x on the dev machine (benchmarks/learn.py)
expected_grid: true # the location's expected dot grid beside the image, for the correction head (docs/results.md)
grid_branch: registration # the grid's shift against the image (normalised cross-correlation): x R^2 -0.12 -> 0.90
quality_dots: true # the quality head also sees the full image measured at the registered dot positions (learn.dots)
precise_bn: true # the kept weights' batch-norm statistics over one pass of the training images (docs/results.md)
aux_pose: 2.0 # privileged, training only: a head on each frame's true contact offset, accepted frames too (docs/learning.md)
