"""``braille-decode``: how well the decoders read — on the plates' true cells and along a cell-accuracy curve.

    braille-decode error_model=outputs/pipeline/read/cell_errors.json out_dir=outputs/decode
    braille-decode eval.accuracies=[0.886] eval.samples=10
    braille-decode llm.base_url=http://127.0.0.1:8000/v1        # the LLM decoder on the same curve

Writes ``decode_eval.json``, ``decode_eval.md`` and ``decode_curve.png``
(:mod:`reconstruct.evaluate`).
"""

from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

from common.app import RunConfig, hydra_main, register_schema
from common.io import atomic_write_bytes, sha256
from common.stamp import claim, fingerprint
from reconstruct.channel import CellErrorModel
from reconstruct.decode import DecodeConfig, LLMConfig
from reconstruct.evaluate import EvalConfig, curve_figure, evaluate, markdown

log = logging.getLogger(__name__)


@dataclass
class DecodeAppConfig(RunConfig):
    """``braille-decode``: the decoders on true cells and through the reader's cell error model."""

    error_model: str | None = None  # a braille-read cell_errors.json; null: the built-in generic rates
    eval: EvalConfig = field(default_factory=EvalConfig)
    decode: DecodeConfig = field(default_factory=DecodeConfig)
    llm: LLMConfig = field(default_factory=LLMConfig)
    figures: bool = True


register_schema("decode_schema", DecodeAppConfig)


def decode_fingerprint(cfg: DecodeAppConfig) -> dict:
    """What ``braille-decode``'s outputs depend on: the config and the error model's bytes."""
    extra = {"cell_errors_sha256": sha256(Path(cfg.error_model))} if cfg.error_model else {}
    return fingerprint(cfg, exclude=("error_model", "figures", "llm", "eval.jobs", "decode.lexicon.cache_dir",
                                     "decode.error_model"), extra=extra)


def run_decode_eval(cfg: DecodeAppConfig, out: Path) -> dict:
    """Evaluate, write the JSON, markdown and figure; returns the result."""
    if cfg.error_model:
        model = CellErrorModel.load(Path(cfg.error_model))
    else:
        log.warning("error_model=null: the built-in generic cell error rates, not the twin's "
                    "(pass a braille-read cell_errors.json)")
        model = CellErrorModel()
    claim(out, "decode", decode_fingerprint(cfg), cfg.overwrite)
    result = evaluate(cfg.eval, model, cfg.decode, cfg.llm, cfg.seed)
    atomic_write_bytes(out / "decode_eval.json", (json.dumps(result, indent=1, ensure_ascii=False) + "\n").encode())
    atomic_write_bytes(out / "decode_eval.md", markdown(result).encode())
    if cfg.figures:
        curve_figure(result, out / "decode_curve.png")
    return result


def _run(app: DecodeAppConfig, out: Path) -> None:
    run_decode_eval(app, out)
    print((out / "decode_eval.md").read_text())
    print(f"wrote {out / 'decode_eval.json'}, {out / 'decode_eval.md'}"
          + (f", {out / 'decode_curve.png'}" if app.figures else ""))


main = hydra_main("decode", DecodeAppConfig, _run, __name__)

if __name__ == "__main__":
    main()
