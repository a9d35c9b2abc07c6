"""Table II from a run's line results: the numbers, the markdown beside the paper, the figures."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from learn.closed_loop.reconstruction import LineResult, LineScore
from reconstruct.cells import cell_boxes
from reconstruct.decode import METHODS
from reconstruct.metrics import PAPER_TABLE2, cell_matches, pct, text_scores


def _by_language(results: Sequence[LineScore], count) -> dict:
    """``{"zh", "en", "all"}`` of ``100 · Σ a / Σ b`` where ``count(line) → (a, b)``."""
    out, tot = {}, [0, 0]
    for lang in ("zh", "en"):
        a = b = 0
        for lr in results:
            if lr.language == lang:
                x, y = count(lr)
                a, b = a + x, b + y
        out[lang] = pct(a, b)
        tot = [tot[0] + a, tot[1] + b]
    out["all"] = pct(*tot)
    return out


def decoding_metrics(results: Sequence[LineScore], method: str) -> dict:
    """One decoder's line accuracy, character error rate and uncertain lines, per language and pooled.

    A line is right when its decoded text equals the plate's (:func:`reconstruct.decode.normalise_text`).
    """
    if any(method not in lr.texts for lr in results):
        return {}
    return text_scores((lr.language, lr.texts[method], lr.truth_text, lr.uncertain.get(method)) for lr in results)


def first_press_share_bound(attempts_per_location: float, t_max: int) -> float | None:
    """The largest share (%) of locations that can have been accepted at their first press.

    A location stops after 1..``t_max`` presses, so ``attempts = Σ_t t·n_t`` with ``Σ_t n_t = 1``;
    the first-press share ``n_1`` is largest when every other location takes all ``t_max`` presses:
    ``n_1 ≤ (t_max − attempts) / (t_max − 1)``. For a strategy that never changes its commands
    (``retry``), the first presses are ``single``'s, so this bounds how many of those its quality head
    accepted — a number the paper does not report, read off the attempts it does.
    """
    if t_max <= 1:
        return None
    return round(100.0 * max(0.0, min(1.0, (t_max - attempts_per_location) / (t_max - 1))), 2)


def press_metrics(results: Sequence[LineScore], t_max: int) -> dict:
    """How a strategy spent its presses and how its quality head judged the kept images.

    ``stopped_at_press``: % of locations that stopped after t presses (t = 1..``t_max``), and
    ``accepted_at_press``: % accepted at press t (q̂ ≥ τq there; the rest kept their best-scoring
    press). ``head_on_kept``: the quality head's verdict (accepted or not) against the inspector's
    (acceptable or not) on the kept images — for ``single`` these are the first presses, so its
    ``false_rejection`` (% of acceptable kept images the head rejected) and ``false_acceptance`` (% of
    accepted ones that are defective) are the head's online error on the world's own presses.
    """
    att = np.array([a for lr in results for a in lr.attempts], int)
    acc = np.array([a for lr in results for a in lr.accepted], bool)
    ok = np.array([a for lr in results for a in lr.acceptable], bool)
    n = len(att)
    counts = {"accepted_acceptable": int(np.sum(acc & ok)), "accepted_defective": int(np.sum(acc & ~ok)),
              "rejected_acceptable": int(np.sum(~acc & ok)), "rejected_defective": int(np.sum(~acc & ~ok))}
    return {
        "stopped_at_press": {str(t): pct(int(np.sum(att == t)), n) for t in range(1, t_max + 1)},
        "accepted_at_press": {str(t): pct(int(np.sum((att == t) & acc)), n) for t in range(1, t_max + 1)},
        "not_accepted": pct(int(np.sum(~acc)), n),
        "head_on_kept": {**counts, "false_rejection": pct(counts["rejected_acceptable"], int(ok.sum())),
                         "false_acceptance": pct(counts["accepted_defective"], int(acc.sum()))},
    }


def strategy_metrics(results: Sequence[LineScore | LineResult], method: str = "noisy_channel", t_max: int = 3) -> dict:
    """Table II numbers of one strategy, from its lines' scores (or results).

    ``line_accuracy`` is the paper's: lines whose text, decoded by ``method`` (the back-translation
    where that decoder did not run), equals the plate's; ``cell_exact`` counts lines whose cells are
    all right, the stricter measure this project reported before. ``presses``: :func:`press_metrics`
    (``t_max``: the run's ``read.t_max``).
    """
    results = [lr.score() if isinstance(lr, LineResult) else lr for lr in results]
    n_retained = sum(len(lr.attempts) for lr in results)
    ok = sum(sum(lr.acceptable) for lr in results)
    attempts = sum(sum(lr.attempts) for lr in results)
    rec = _by_language(results, lambda lr: cell_matches(lr.read, lr.truth))
    decoders = {m: d for m in METHODS if (d := decoding_metrics(results, m))}
    headline = method if method in decoders else "backtranslate"
    cell_exact = _by_language(results, lambda lr: (int(lr.exact), 1))
    return {
        "attempts_per_location": round(attempts / max(n_retained, 1), 3),
        "tactile_quality": pct(ok, n_retained),
        "reconstruction": rec,
        "line_accuracy": decoders[headline]["line_accuracy"]["all"] if decoders else None,
        "decoder": headline,
        "line_accuracy_by_language": decoders[headline]["line_accuracy"] if decoders else None,
        "cer": decoders[headline]["cer"] if decoders else None,
        "cell_exact": cell_exact["all"],
        "cell_exact_by_language": cell_exact,
        "decoders": decoders,
        "n_locations": n_retained,
        "n_lines": len(results),
        "accepted_locations": sum(sum(lr.accepted) for lr in results),
        "presses": press_metrics(results, t_max),
    }


def table2_markdown(table: dict) -> str:
    """``table2.md``: each strategy beside the paper's row."""
    first = next(iter(table["strategies"].values()), {})
    lines = ["# Table II — online Braille reading", "",
             f"Line accuracy as the paper counts it: decoded text = plate text (decoder: {first.get('decoder', '?')}; "
             "the paper's is an LLM); cell-exact: every cell of the line right.", "",
             "| strategy | source | att./loc. | tactile quality % | reconstruction C/E/All % | line acc. % "
             "C/E/All | CER % | cell-exact lines % | locations |",
             "|---|---|---|---|---|---|---|---|---|"]

    def f(v):
        return "—" if v is None else f"{v:.1f}"

    def trio(d):
        return "—" if not d else f"{f(d['zh'])}/{f(d['en'])}/{f(d['all'])}"

    for name, m in table["strategies"].items():
        lines.append(f"| {name} | braille-twin | {m['attempts_per_location']:.2f} | {f(m['tactile_quality'])} | "
                     f"{trio(m['reconstruction'])} | {trio(m.get('line_accuracy_by_language'))} | "
                     f"{f((m.get('cer') or {}).get('all'))} | {f(m.get('cell_exact'))} | {m['n_locations']} |")
        if name in PAPER_TABLE2:
            p = PAPER_TABLE2[name]
            lines.append(f"| {name} | paper | {p['attempts_per_location']:.2f} | {p['tactile_quality']:.1f} | "
                         f"{trio(p['reconstruction'])} | —/—/{p['line_accuracy']:.1f} | — | — | 448 |")
    decoders = sorted({d for m in table["strategies"].values() for d in m.get("decoders", {})})
    if decoders:
        lines += ["", "Line accuracy % (C/E/All) and CER % (All) by decoder:", "",
                  "| strategy | " + " | ".join(decoders) + " |", "|---|" + "---|" * len(decoders)]
        for name, m in table["strategies"].items():
            cells = []
            for d in decoders:
                x = m.get("decoders", {}).get(d)
                cells.append("—" if not x else f"{trio(x['line_accuracy'])} · CER {f(x['cer']['all'])}"
                             + (f" · {x['uncertain_lines']} uncertain" if x["uncertain_lines"] else ""))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if all("presses" in m for m in table["strategies"].values()) and table["strategies"]:
        t_max = len(first["presses"]["stopped_at_press"])
        lines += ["", "Presses per location, and the quality head's verdict (q̂ ≥ τq) against the inspector's on the "
                  f"kept images (for single: the first presses). The paper reports only attempts; with at most {t_max} "
                  "presses they bound its first-press acceptance: ≤ (T_max − attempts) / (T_max − 1).", "",
                  "| strategy | source | accepted at press " + " / ".join(map(str, range(1, t_max + 1)))
                  + " % | not accepted % | head: false rejections % of acceptable kept | false acceptances % of "
                  "accepted |", "|---|---|---|---|---|---|"]
        for name, m in table["strategies"].items():
            p = m["presses"]
            h = p["head_on_kept"]
            lines.append(f"| {name} | braille-twin | {' / '.join(f(v) for v in p['accepted_at_press'].values())} | "
                         f"{f(p['not_accepted'])} | {f(h['false_rejection'])} | {f(h['false_acceptance'])} |")
            if name in PAPER_TABLE2 and PAPER_TABLE2[name]["attempts_per_location"] > 1:
                bound = first_press_share_bound(PAPER_TABLE2[name]["attempts_per_location"], t_max)
                lines.append(f"| {name} | paper | ≤ {f(bound)}" + " / —" * (t_max - 1) + " | — | — | — |")
    return "\n".join(lines) + "\n"


FIGURE_WIDTH_PX = 1800  # a plate's figure is at most this wide (its maps scaled down to fit)


def line_figure(results: list[LineResult], path: Path, title: str) -> None:
    """M and M_r of a plate's lines with the cell grid; wrong cells in red.

    The maps are scaled to the figure's width first (area averaging, on the grey maps), and the cell
    boxes and captions drawn at that size, so the lines and the text are the figure's own pixels.
    """
    width = max(lr.M_r.shape[1] for lr in results)
    scale = min(1.0, FIGURE_WIDTH_PX / width)

    def scaled(img: np.ndarray) -> np.ndarray:
        if scale == 1.0:
            return img
        size = (max(1, round(img.shape[1] * scale)), max(1, round(img.shape[0] * scale)))
        return cv2.resize(img, size, interpolation=cv2.INTER_AREA)

    rows = []
    for lr in results:
        fm, g = lr.fused, lr.geometry
        n = max(len(lr.truth), len(lr.read))
        wrong = [k >= len(lr.read) or k >= len(lr.truth) or lr.read[k] != lr.truth[k] for k in range(n)]
        boxes = [np.round(fm.to_pixels(np.array([[bx0, by0], [bx1, by1]])) * scale).astype(int)
                 for bx0, by0, bx1, by1 in cell_boxes(lr.first_dot1, n, g)]
        panels = []
        for img in ((np.clip(lr.fused.M, 0, 1) * 255).astype(np.uint8), lr.M_r):
            rgb = cv2.cvtColor(scaled(img), cv2.COLOR_GRAY2BGR)
            for k, ((c0, r0), (c1, r1)) in enumerate(boxes):
                cv2.rectangle(rgb, (c0, r0), (c1, r1), (40, 40, 230) if wrong[k] else (60, 180, 60), 1)
            panels.append(rgb)
        bar = np.full((22, panels[0].shape[1], 3), 32, np.uint8)
        cv2.putText(bar, f"line {lr.line + 1}: {len(lr.truth)} cells, {sum(wrong)} wrong (red); top M, bottom M_r",
                    (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        rows += [bar, *panels]
    width = max(r.shape[1] for r in rows)
    head = np.full((30, width, 3), 0, np.uint8)
    cv2.putText(head, title, (6, 21), cv2.FONT_HERSHEY_SIMPLEX, 0.65, (255, 255, 255), 1, cv2.LINE_AA)
    cv2.imwrite(str(path), np.vstack([head, *(np.pad(r, ((0, 0), (0, width - r.shape[1]), (0, 0))) for r in rows)]))


def import_pyplot():
    """Pyplot (matplotlib) on the Agg backend (≈ 1.9 s to import the first time)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def bar_chart(table: dict, path: Path) -> None:
    """Table II against the paper (tactile quality, reconstruction, line accuracy)."""
    plt = import_pyplot()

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
