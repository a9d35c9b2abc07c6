# braille-read: closed-loop reading of the 10 online plates with each strategy → Table II.
#   braille-read policy=outputs/train/policy.pt out_dir=outputs/read
#   braille-read strategies=[full] plates=[en06] lines=[0]
#   braille-read -m strategies=[single],[retry],[position],[full],[oracle]   # one job per strategy
#   braille-read llm.base_url=http://127.0.0.1:8000/v1                       # optional LLM decoder
defaults:
  - read_schema
  - perturbation: paper
  - _self_

out_dir: null
policy: outputs/train/policy.pt
seed: 0
