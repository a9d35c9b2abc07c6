# braille-pipeline: plates → collect → train → read (all strategies) → decode (line accuracy curve) → report.
#   braille-pipeline                          # the paper's design at CPU scale (≈ 9 min on 2 cores)
#   braille-pipeline pipeline=quick           # minutes
#   braille-pipeline pipeline=paper           # full scale, GPU for training
defaults:
  - pipeline_schema
  - pipeline: default
  - perturbation: paper                       # online reading: calibrated to the paper's single press
  - perturbation@demo_perturbation: hard       # demonstrations: harder starts, as the paper's offline data
  - _self_

out_dir: outputs/pipeline
seed: 0
overwrite: false                      # true: redo every stage from scratch
