"""Table II from a run's line results: the numbers, the markdown beside the paper, the figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from learn.closed_loop.reconstruction import LineResult, LineScore
from reconstruct.cells import cell_boxes
from reconstruct.metrics import PAPER_TABLE2, cell_matches, pct


def strategy_metrics(results: Sequence[LineScore | LineResult]) -> dict:
    """Table II numbers of one strategy, from its lines' scores (or results)."""
    results = [lr.score() if isinstance(lr, LineResult) else lr for lr in results]
    n_retained = sum(len(lr.attempts) for lr in results)
    ok = sum(sum(lr.acceptable) for lr in results)
    attempts = sum(sum(lr.attempts) for lr in results)
    rec = {}
    for lang in ("zh", "en"):
        c = t = 0
        for lr in results:
            if lr.language == lang:
                a, b = cell_matches(lr.read, lr.truth)
                c, t = c + a, t + b
        rec[lang] = (c, t)
    all_c, all_t = rec["zh"][0] + rec["en"][0], rec["zh"][1] + rec["en"][1]
    en_lines = [lr for lr in results if lr.language == "en"]
    text_ok = pct(sum(1 for lr in en_lines if lr.text == lr.truth_text), len(en_lines))
    return {
        "attempts_per_location": round(attempts / max(n_retained, 1), 3),
        "tactile_quality": pct(ok, n_retained),
        "reconstruction": {"zh": pct(*rec["zh"]), "en": pct(*rec["en"]), "all": pct(all_c, all_t)},
        "line_accuracy": pct(sum(lr.exact for lr in results), len(results)),
        "n_locations": n_retained,
        "n_lines": len(results),
        "accepted_locations": sum(sum(lr.accepted) for lr in results),
        "english_text_accuracy": text_ok,
    }


def table2_markdown(table: dict) -> str:
    """``table2.md``: each strategy beside the paper's row."""
    lines = ["# Table II — online Braille reading (10 online plates, all 4 lines)", "",
             "| strategy | source | att./loc. | tactile quality % | reconstruction C/E/All % | line acc. % "
             "| locations |",
             "|---|---|---|---|---|---|---|"]
    def f(v):
        return "—" if v is None else f"{v:.1f}"

    for name, m in table["strategies"].items():
        r = m["reconstruction"]
        lines.append(f"| {name} | braille-twin | {m['attempts_per_location']:.2f} | {f(m['tactile_quality'])} | "
                     f"{f(r['zh'])}/{f(r['en'])}/{f(r['all'])} | {f(m['line_accuracy'])} | {m['n_locations']} |")
        if name in PAPER_TABLE2:
            p = PAPER_TABLE2[name]
            pr = p["reconstruction"]
            lines.append(f"| {name} | paper | {p['attempts_per_location']:.2f} | {p['tactile_quality']:.1f} | "
                         f"{pr['zh']:.1f}/{pr['en']:.1f}/{pr['all']:.1f} | {p['line_accuracy']:.1f} | 448 |")
    return "\n".join(lines) + "\n"


def line_figure(results: list[LineResult], path: Path, title: str) -> None:
    """M and M_r of a plate's lines with the cell grid; wrong cells in red."""
    rows = []
    for lr in results:
        fm, g = lr.fused, lr.geometry
        M = (np.clip(lr.fused.M, 0, 1) * 255).astype(np.uint8)
        Mr = lr.M_r
        panels = []
        for img in (M, Mr):
            rgb = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
            n = max(len(lr.truth), len(lr.read))
            for k, (bx0, by0, bx1, by1) in enumerate(cell_boxes(lr.first_dot1, n, g)):
                (c0, r0), (c1, r1) = fm.to_pixels(np.array([[bx0, by0], [bx1, by1]])).astype(int)
                wrong = k >= len(lr.read) or k >= len(lr.truth) or lr.read[k] != lr.truth[k]
                cv2.rectangle(rgb, (c0, r0), (c1, r1), (40, 40, 230) if wrong else (60, 180, 60), 2)
            panels.append(rgb)
        strip = np.vstack(panels)
        bar = np.full((28, strip.shape[1], 3), 32, np.uint8)
        wrong = sum(1 for k in range(max(len(lr.read), len(lr.truth)))
                    if k >= len(lr.read) or k >= len(lr.truth) or lr.read[k] != lr.truth[k])
        cv2.putText(bar, f"line {lr.line + 1}: {len(lr.truth)} cells, {wrong} wrong (red); top M, bottom M_r",
                    (6, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        rows.append(np.vstack([bar, strip]))
    width = max(r.shape[1] for r in rows)
    rows = [np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows]
    head = np.full((34, width, 3), 0, np.uint8)
    cv2.putText(head, title, (6, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.75, (255, 255, 255), 1, cv2.LINE_AA)
    sheet = np.vstack([head, *rows])
    scale = min(1.0, 1800 / sheet.shape[1])
    cv2.imwrite(str(path), cv2.resize(sheet, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA))


def bar_chart(table: dict, path: Path) -> None:
    """Table II against the paper (tactile quality, reconstruction, line accuracy)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(table["strategies"])
    metrics = [("tactile_quality", "tactile quality %"), ("reconstruction", "reconstruction (all) %"),
               ("line_accuracy", "line accuracy %")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    for ax, (key, label) in zip(axes, metrics, strict=True):
        ours = [(table["strategies"][n][key]["all"] if key == "reconstruction" else table["strategies"][n][key]) or 0.0
                for n in names]
        paper = [(PAPER_TABLE2[n][key]["all"] if key == "reconstruction" else PAPER_TABLE2[n][key])
                 if n in PAPER_TABLE2 else np.nan for n in names]
        x = np.arange(len(names))
        ax.bar(x - 0.2, ours, 0.4, label="braille-twin")
        ax.bar(x + 0.2, paper, 0.4, label="paper")
        ax.set_xticks(x, names)
        ax.set_title(label)
        ax.set_ylim(0, 100)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
