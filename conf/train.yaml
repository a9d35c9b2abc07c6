# braille-train: the Multi-Head ResNet-18 policy on an exported dataset; Table I on its test split.
#   braille-train                                         # train=cpu on outputs/collect/dataset
#   braille-train dataset=outputs/quick/dataset train.epochs=2
#   braille-train train=paper                             # 700 × 400, 50 epochs, batch 16 (GPU)
#   braille-train resume=outputs/train/last.pt            # continue an interrupted run
defaults:
  - train_schema
  - train: cpu
  - _self_

out_dir: null
dataset: outputs/collect/dataset
seed: 0
resume: null
