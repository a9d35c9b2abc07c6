"""Decoding benchmarks (JSON): the noisy-channel decoder's milliseconds per line on one core.

    .venv/bin/python -m benchmarks.decode [--error-model outputs/pipeline/read/cell_errors.json] [--repeats 3]

* ``lexicon_build_s`` / ``lexicon_load_s``: building each table's lexicon (once per machine: wordfreq /
  jieba through liblouis) and reading it back from the cache.
* ``ms_per_line``: decoding the 56 lines of the test and online plates, on their true cells and
  through the cell error model at the paper's full-strategy cell accuracy (88.6 %), one thread,
  per language: mean, median, 95th percentile and max (target: mean ≤ 50 ms).
* ``backtranslate_ms_per_line``: liblouis back-translation of the same lines, for scale.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import reconstruct.lexicon as lx  # noqa: E402
from benchmarks.host import host  # noqa: E402
from reconstruct.channel import CellErrorModel  # noqa: E402
from reconstruct.decode import NoisyChannelDecoder, decode_cells  # noqa: E402
from reconstruct.evaluate import PAPER_FULL_CELL_ACCURACY, TEST_AND_ONLINE, corpus_lines  # noqa: E402


def _stats(xs: list[float]) -> dict:
    xs = sorted(xs)
    return {"mean": round(statistics.fmean(xs), 2), "median": round(statistics.median(xs), 2),
            "p95": round(xs[int(0.95 * (len(xs) - 1))], 2), "max": round(xs[-1], 2), "n": len(xs)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--error-model", default=None)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    model = CellErrorModel.load(Path(args.error_model)) if args.error_model else CellErrorModel()
    lines = corpus_lines(TEST_AND_ONLINE)
    out: dict = {"host": host(), "error_model": model.source, "cpu_count": os.cpu_count(), "lexicon_build_s": {},
                 "lexicon_load_s": {}}
    with tempfile.TemporaryDirectory() as tmp:
        cfg = lx.LexiconConfig(cache_dir=tmp)
        for table in sorted({ln.table for ln in lines}):
            t = time.perf_counter()
            lx.lexicon(table, cfg)
            out["lexicon_build_s"][table] = round(time.perf_counter() - t, 2)
            lx._cached.cache_clear()
            t = time.perf_counter()
            lx.lexicon(table, cfg)
            out["lexicon_load_s"][table] = round(time.perf_counter() - t, 2)
        noisy_model = model.at_accuracy(PAPER_FULL_CELL_ACCURACY, [c for ln in lines for c in ln.cells])
        conditions = {"true_cells": (model, [(ln, ln.cells) for ln in lines]),
                      "at_88.6": (noisy_model, [(ln, noisy_model.sample(ln.cells, np.random.default_rng([3, k])))
                                                for k, ln in enumerate(lines)])}
        out["ms_per_line"] = {}
        for name, (m, items) in conditions.items():
            dec = NoisyChannelDecoder(m, lexicon_cfg=cfg)
            for table in {ln.table for ln, _ in items}:  # compile and warm up outside the timing
                dec.decode([1, 2, 3], table)
            times: dict[str, list[float]] = {"en": [], "zh": []}
            for _ in range(args.repeats):
                for ln, read in items:
                    t = time.perf_counter()
                    dec.decode(read, ln.table)
                    times[ln.language].append(1000 * (time.perf_counter() - t))
            out["ms_per_line"][name] = {lang: _stats(v) for lang, v in times.items()}
            out["ms_per_line"][name]["all"] = _stats(times["en"] + times["zh"])
        t = time.perf_counter()
        for ln in lines:
            decode_cells(ln.cells, ln.table)
        out["backtranslate_ms_per_line"] = round(1000 * (time.perf_counter() - t) / len(lines), 3)
    out["target_mean_ms"] = 50
    out["met"] = all(v["all"]["mean"] <= 50 for v in out["ms_per_line"].values())
    print(json.dumps(out))


if __name__ == "__main__":
    main()
