# braille-decode: the decoders on the plates' true cells and along a cell-accuracy curve.
#   braille-decode error_model=outputs/pipeline/read/cell_errors.json out_dir=outputs/decode
#   braille-decode eval.accuracies=[0.886] eval.samples=10
#   braille-decode llm.base_url=http://127.0.0.1:8000/v1    # the LLM decoder on the same curve
defaults:
  - decode_schema
  - _self_

out_dir: null
error_model: null     # a braille-read output's cell_errors.json (the twin's own errors); null: generic rates
seed: 0
