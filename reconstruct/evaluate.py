"""How well a decoder reads: on the plates' true cells, and along a curve of cell accuracy (``braille-decode``).

* **True cells**: every line of the chosen plates translated by liblouis and decoded as it stands —
  the decoder's own ceiling (Chinese homophones share cells, so even perfect cells can be misread).
* **Curve**: for each cell accuracy ``a`` the reader's cell error model (:mod:`reconstruct.channel`,
  learnt from the twin by ``braille-read``) is scaled until its expected accuracy over the lines'
  cells is ``a``; each line is then read ``samples`` times through that channel (seeded by
  ``(seed, accuracy index, line index, sample)``) and decoded by each decoder, the noisy-channel one
  knowing the channel it reads through. Reported per decoder, per language and pooled: the cell
  accuracy actually drawn, line accuracy (decoded text = plate text after
  :func:`reconstruct.decode.normalise_text`) and character error rate.

Lines are decoded in ``jobs`` worker processes (:func:`common.workers.in_workers`); the result does
not depend on ``jobs``.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field

import numpy as np

from plates.corpus import corpus
from plates.translate import DEFAULT_TABLE, translate
from reconstruct.channel import CellErrorModel
from reconstruct.decode import (
    METHODS,
    DecodeConfig,
    LLMConfig,
    LLMDecoder,
    NoisyChannelDecoder,
    decode_cells,
    normalise_text,
)
from reconstruct.metrics import text_scores

log = logging.getLogger(__name__)

TEST_AND_ONLINE = ["en04", "en05", "zh04", "zh05", "en06", "en07", "en08", "en09", "en10", "zh06", "zh07", "zh08",
                   "zh09", "zh10"]
PAPER_FULL_CELL_ACCURACY = 0.886  # the paper's full strategy, reconstruction All (Table II)


@dataclass
class Line:
    """A plate line to decode: its text, table and true cells."""

    plate_id: str
    line: int
    language: str
    table: str
    text: str
    cells: list[int]


def corpus_lines(plates: list[str]) -> list[Line]:
    """The lines of corpus plates with their liblouis cells."""
    entries = corpus()
    unknown = [p for p in plates if p not in entries]
    if unknown:
        raise ValueError(f"plates={list(plates)}: unknown {unknown}; corpus plates are {list(entries)}")
    out = []
    for pid in plates:
        e = entries[pid]
        table = DEFAULT_TABLE[e.language]
        for j, text in enumerate(e.lines):
            out.append(Line(pid, j, e.language, table, text, list(translate(text, table).masks)))
    return out


@dataclass
class EvalConfig:
    """What ``braille-decode`` evaluates."""

    plates: list[str] = field(default_factory=lambda: list(TEST_AND_ONLINE))
    true_cell_plates: list[str] = field(default_factory=lambda: list(corpus()))
    accuracies: list[float] = field(default_factory=lambda: [0.70, 0.75, 0.80, 0.85, PAPER_FULL_CELL_ACCURACY,
                                                             0.90, 0.95, 1.0])
    samples: int = 3  # noisy readings of each line at each accuracy
    decoders: list[str] = field(default_factory=lambda: ["noisy_channel", "backtranslate"])  # + llm with llm.base_url
    jobs: int = 2

    def __post_init__(self) -> None:
        bad = [a for a in self.accuracies if not (isinstance(a, int | float) and 0.0 < a <= 1.0)]
        if bad or not self.accuracies:
            raise ValueError(f"eval.accuracies={list(self.accuracies)}: need cell accuracies in (0, 1]")
        if not 1 <= self.samples <= 1000:
            raise ValueError(f"eval.samples={self.samples}: allowed 1..1000")
        unknown = [d for d in self.decoders if d not in METHODS]
        if unknown or not self.decoders:
            raise ValueError(f"eval.decoders={list(self.decoders)}: allowed {list(METHODS)}")
        if not 1 <= self.jobs <= 64:
            raise ValueError(f"eval.jobs={self.jobs}: need 1..64 worker processes")


def _decode_all(items: list[tuple[list[int], str]], method: str, model: CellErrorModel | None, dcfg: DecodeConfig,
                llm_cfg: LLMConfig | None) -> list[tuple[str, bool]]:
    """Decode ``(cells, table)`` items with one decoder: ``(text, uncertain)`` each."""
    if method == "backtranslate":
        return [(d.text, d.uncertain) for d in (decode_cells(c, t) for c, t in items)]
    if method == "llm":
        llm = LLMDecoder(llm_cfg)
        return [(d.text, d.uncertain) for d in (llm.decode_line(c, t) for c, t in items)]
    dec = NoisyChannelDecoder(model, dcfg.noisy_channel, dcfg.lexicon)
    return [(d.text, d.uncertain) for d in (dec.decode(c, t) for c, t in items)]


def _parallel(items, method, model, dcfg, llm_cfg, jobs: int) -> list[tuple[str, bool]]:
    if jobs <= 1 or method == "llm" or len(items) < 2 * jobs:
        return _decode_all(items, method, model, dcfg, llm_cfg)
    from common.workers import in_workers

    chunks = [items[k::jobs] for k in range(jobs)]
    parts = in_workers(jobs, _decode_all, ((c, method, model, dcfg, llm_cfg) for c in chunks))
    out: list = [None] * len(items)
    for k, part in enumerate(parts):
        out[k::jobs] = part
    return out


def score_lines(lines: list[Line], texts: list[tuple[str, bool]]) -> dict:
    """Line accuracy, CER and uncertain lines per language and pooled (:func:`reconstruct.metrics.text_scores`)."""
    return text_scores((ln.language, t, ln.text, u) for ln, (t, u) in zip(lines, texts, strict=True))


def evaluate(cfg: EvalConfig, model: CellErrorModel, dcfg: DecodeConfig, llm_cfg: LLMConfig | None = None,
             seed: int = 0) -> dict:
    """The true-cell table and the accuracy curve (module docstring) as a JSON-able dict."""
    decoders = list(cfg.decoders) + (["llm"] if llm_cfg is not None and llm_cfg.base_url and "llm" not in
                                     cfg.decoders else [])
    if "llm" in decoders and (llm_cfg is None or not llm_cfg.base_url):
        raise ValueError("eval.decoders has llm: set llm.base_url to an OpenAI-compatible endpoint")
    jobs = max(1, min(cfg.jobs, os.cpu_count() or 1))
    result = {"model": model.to_json(), "decoders": decoders, "seed": seed, "samples": cfg.samples}
    truth_lines = corpus_lines(cfg.true_cell_plates)
    items = [(ln.cells, ln.table) for ln in truth_lines]
    result["true_cells"] = {"plates": list(cfg.true_cell_plates), "decoders": {}}
    for method in decoders:
        texts = _parallel(items, method, model, dcfg, llm_cfg, jobs)
        scored = score_lines(truth_lines, texts)
        scored["wrong"] = [{"plate": ln.plate_id, "line": ln.line, "truth": ln.text, "decoded": t}
                           for ln, (t, _u) in zip(truth_lines, texts, strict=True)
                           if normalise_text(t, ln.language) != normalise_text(ln.text, ln.language)]
        result["true_cells"]["decoders"][method] = scored
        log.info("true cells, %s: line accuracy %s, CER %s", method, scored["line_accuracy"], scored["cer"])
    lines = corpus_lines(cfg.plates)
    all_cells = [c for ln in lines for c in ln.cells]
    curve = []
    for ai, acc in enumerate(cfg.accuracies):
        m = model.at_accuracy(float(acc), all_cells)
        noisy, owners = [], []
        right = total = 0
        for li, ln in enumerate(lines):
            for s in range(cfg.samples):
                read = m.sample(ln.cells, np.random.default_rng([seed, ai, li, s]))
                noisy.append((read, ln.table))
                owners.append(ln)
                n = max(len(read), len(ln.cells))
                right += sum(1 for k in range(min(len(read), len(ln.cells))) if read[k] == ln.cells[k])
                total += n
        point = {"target_cell_accuracy": float(acc), "cell_accuracy": round(100.0 * right / total, 2),
                 "scale": m.source, "decoders": {}}
        for method in decoders:
            texts = _parallel(noisy, method, m, dcfg, llm_cfg, jobs)
            point["decoders"][method] = score_lines(owners, texts)
        curve.append(point)
        log.info("cell accuracy %.1f %%: %s", point["cell_accuracy"],
                 {k: v["line_accuracy"]["all"] for k, v in point["decoders"].items()})
    result["curve"] = {"plates": list(cfg.plates), "points": curve}
    return result


def markdown(result: dict) -> str:
    """``decode_eval.md``: the true-cell table and the curve."""
    def f(v):
        return "—" if v is None else f"{v:.1f}"

    out = ["# Decoding — line accuracy (decoded text = plate text) and character error rate", "",
           f"True cells of plates {', '.join(result['true_cells']['plates'])}:", "",
           "| decoder | line acc. % zh / en / all | CER % zh / en / all | uncertain lines |", "|---|---|---|---|"]
    for method, s in result["true_cells"]["decoders"].items():
        la, ce = s["line_accuracy"], s["cer"]
        out.append(f"| {method} | {f(la['zh'])} / {f(la['en'])} / {f(la['all'])} | {f(ce['zh'])} / {f(ce['en'])} / "
                   f"{f(ce['all'])} | {s['uncertain_lines']} |")
    out += ["", f"Through the reader's cell error model scaled to each cell accuracy ({result['samples']} readings "
            f"per line, plates {', '.join(result['curve']['plates'])}); line accuracy % zh / en / all:", "",
            "| cell accuracy % | " + " | ".join(result["decoders"]) + " |", "|---|" + "---|" * len(result["decoders"])]
    for p in result["curve"]["points"]:
        cells = [f"{f(d['line_accuracy']['zh'])} / {f(d['line_accuracy']['en'])} / **{f(d['line_accuracy']['all'])}**"
                 for d in p["decoders"].values()]
        out.append(f"| {p['cell_accuracy']:.1f} (target {100 * p['target_cell_accuracy']:.1f}) | "
                   + " | ".join(cells) + " |")
    m = result["model"]
    out += ["", f"Cell error model: {m['source']}; miss per dot {[round(x, 4) for x in m['miss']]}, add "
            f"{[round(x, 4) for x in m['add']]}, shift {m['shift']:.4f}."]
    return "\n".join(out) + "\n"


def curve_figure(result: dict, path) -> None:
    """Line accuracy against cell accuracy, one line per decoder, the paper's full row marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    pts = result["curve"]["points"]
    x = [p["cell_accuracy"] for p in pts]
    for method in result["decoders"]:
        y = [p["decoders"][method]["line_accuracy"]["all"] or 0.0 for p in pts]
        ax.plot(x, y, "o-", label=method)
    ax.plot([100 * PAPER_FULL_CELL_ACCURACY], [80.0], "k*", ms=12, label="paper (full, LLM decoder)")
    ax.set_xlabel("cell accuracy %")
    ax.set_ylabel("line accuracy % (text exact)")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)

