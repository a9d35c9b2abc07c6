"""Select the decoder's context weights λ on the offline plates only (never the test or online plates).

    .venv/bin/python scripts/select_context_weight.py outputs/pipeline/read/cell_errors.json

For each language and λ: line accuracy on the true cells of the offline plates (en01–en03, zh01–zh03)
and through the cell error model scaled to the paper's full-strategy cell accuracy (88.6 %), 5 readings
per line. Prints JSON; the shipped defaults (``decode.noisy_channel.context_weight_*``) are its choice.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from reconstruct.channel import CellErrorModel
from reconstruct.decode import NoisyChannelConfig, NoisyChannelDecoder, normalise_text
from reconstruct.evaluate import PAPER_FULL_CELL_ACCURACY, corpus_lines

OFFLINE = {"en": ["en01", "en02", "en03"], "zh": ["zh01", "zh02", "zh03"]}
GRID = [0.0, 0.1, 0.2, 0.3, 0.5, 0.7]


def main() -> None:
    """Print the selection as JSON."""
    model = CellErrorModel.load(sys.argv[1]) if len(sys.argv) > 1 else CellErrorModel()
    out = {"model": model.source, "languages": {}}
    for lang, plates in OFFLINE.items():
        lines = corpus_lines(plates)
        noisy_model = model.at_accuracy(PAPER_FULL_CELL_ACCURACY, [c for ln in lines for c in ln.cells])
        reads = [(ln, noisy_model.sample(ln.cells, np.random.default_rng([7, k, s])))
                 for k, ln in enumerate(lines) for s in range(5)]
        rows = {}
        for lam in GRID:
            cfg = NoisyChannelConfig(**{f"context_weight_{lang}": lam})
            clean = NoisyChannelDecoder(model, cfg)
            noisy = NoisyChannelDecoder(noisy_model, cfg)
            true_ok = sum(normalise_text(clean.decode(ln.cells, ln.table).text, lang) == normalise_text(ln.text, lang)
                          for ln in lines)
            noisy_ok = sum(normalise_text(noisy.decode(r, ln.table).text, lang) == normalise_text(ln.text, lang)
                           for ln, r in reads)
            rows[lam] = {"true_cells": round(100 * true_ok / len(lines), 1),
                         "at_88.6": round(100 * noisy_ok / len(reads), 1)}
        best = max(rows, key=lambda lam: (rows[lam]["true_cells"] + rows[lam]["at_88.6"], -lam))
        out["languages"][lang] = {"plates": plates, "by_weight": rows, "selected": best}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
