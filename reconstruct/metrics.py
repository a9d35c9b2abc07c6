"""Reading metrics (paper Table II), pure code.

* tactile quality: % of retained images without missing, incomplete, merged, deformed or spurious
  dots (the inspector's verdict, computed independently of the decoder);
* tactile reconstruction: % of the plate's cells whose six positions all match the reconstruction
  (a cell the reconstruction lacks counts as wrong; extra trailing cells count as wrong too);
* Braille-line accuracy: % of lines whose reconstructed cell sequence equals the plate's exactly
  (for English also the text of the back-translation);
* attempts per location: presses per trajectory location.
"""

from __future__ import annotations

PAPER_TABLE2 = {
    "single": {"attempts_per_location": 1.00, "tactile_quality": 61.4,
               "reconstruction": {"zh": 62.5, "en": 65.9, "all": 64.0}, "line_accuracy": 32.5},
    "retry": {"attempts_per_location": 2.36, "tactile_quality": 62.9,
              "reconstruction": {"zh": 62.5, "en": 66.8, "all": 64.4}, "line_accuracy": 32.5},
    "position": {"attempts_per_location": 1.84, "tactile_quality": 81.9,
                 "reconstruction": {"zh": 79.6, "en": 80.5, "all": 80.0}, "line_accuracy": 60.0},
    "full": {"attempts_per_location": 1.42, "tactile_quality": 94.0,
             "reconstruction": {"zh": 88.9, "en": 88.2, "all": 88.6}, "line_accuracy": 80.0},
}


def cell_matches(read: list[int], truth: list[int]) -> tuple[int, int]:
    """``(correct, total)``: cells of the plate line whose six positions match, over max(len) cells."""
    n = max(len(read), len(truth))
    correct = sum(1 for k in range(min(len(read), len(truth))) if read[k] == truth[k])
    return correct, n


def pct(a: float, b: float) -> float | None:
    """Percentage; ``None`` when there is nothing to count."""
    return round(100.0 * a / b, 2) if b else None


def text_scores(rows) -> dict:
    """Decoded text against the plate's, per language and pooled.

    ``rows``: ``(language, decoded, truth, uncertain)`` per line. Returns ``line_accuracy`` (% of lines
    whose normalised texts are equal, :func:`reconstruct.decode.normalise_text`), ``cer`` (% character
    error rate: Levenshtein edits over the truth's characters), ``lines`` (per language) and
    ``uncertain_lines``; each of the first three as ``{"zh", "en", "all"}``.
    """
    from reconstruct.decode import normalise_text, text_errors

    rows = list(rows)
    out: dict = {"line_accuracy": {}, "cer": {}, "lines": {}}
    pooled = [0, 0, 0, 0]
    for lang in ("zh", "en"):
        n = right = edits = chars = 0
        for language, decoded, truth, _u in rows:
            if language != lang:
                continue
            n += 1
            right += normalise_text(decoded, lang) == normalise_text(truth, lang)
            e, c = text_errors(decoded, truth, lang)
            edits, chars = edits + e, chars + c
        out["line_accuracy"][lang], out["cer"][lang], out["lines"][lang] = pct(right, n), pct(edits, chars), n
        pooled = [pooled[0] + right, pooled[1] + n, pooled[2] + edits, pooled[3] + chars]
    out["line_accuracy"]["all"], out["cer"]["all"] = pct(pooled[0], pooled[1]), pct(pooled[2], pooled[3])
    out["lines"]["all"] = pooled[1]
    out["uncertain_lines"] = sum(bool(r[3]) for r in rows)
    return out
