r"""The cell error model: how the reader turns a plate's cell into the cell it reports.

Per cell, with probability ``shift`` the reader sees the cell displaced by one dot column (left:
dots 4 5 6 read as 1 2 3 and the right column empty; right: the reverse, each half of ``shift``);
otherwise each of the six positions independently

* loses a dot that is there with probability ``miss[d]`` (an incomplete or missing dot),
* gains a dot that is not there with probability ``add[d]`` (a spurious dot, a blob split at the
  wrong place), for position ``d`` = dot 1…6.

So :math:`P(o \mid t) = (1-s)\prod_d P_d(o_d \mid t_d) + \tfrac{s}{2}\prod_d P_d(o_d \mid L(t)_d)
+ \tfrac{s}{2}\prod_d P_d(o_d \mid R(t)_d)` over the 64 × 64 pairs of six-dot cells.

It is learnt from the twin itself: :func:`fit` counts, over the lines read on the validation plates,
cells read as a column shift of the truth, and per position the dots there/absent and those
missed/added in the other cells (a cell the reading lacks counts as read blank). The rates are the
posterior means under a Jeffreys prior, Beta(½, ½): ``(k + ½) / (n + 1)``, so a position that never
failed in a few hundred cells keeps a small, non-zero rate. The counts are saved with the rates.

:meth:`CellErrorModel.at_accuracy` scales every rate by one factor until the expected cell accuracy
over a set of cells reaches a target — how the decoding curve sweeps cell accuracy while keeping the
twin's *shape* of errors (misses against additions, which positions).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from common.io import atomic_write_bytes

BITS = np.array([[(m >> d) & 1 for d in range(6)] for m in range(64)], np.int8)  # (64, 6)


def shift_left(m: int) -> int:
    """The cell displaced one column left: its right column (4 5 6) read as the left (1 2 3)."""
    return (m >> 3) & 0x7


def shift_right(m: int) -> int:
    """The cell displaced one column right: its left column read as the right."""
    return (m & 0x7) << 3


@dataclass
class CellErrorModel:
    """Per-position miss and add rates, a column-shift rate, and the counts they came from."""

    miss: list[float] = field(default_factory=lambda: [0.02] * 6)
    add: list[float] = field(default_factory=lambda: [0.005] * 6)
    shift: float = 0.002
    counts: dict = field(default_factory=dict)
    source: str = "default"

    def __post_init__(self) -> None:
        for name in ("miss", "add"):
            v = getattr(self, name)
            if len(v) != 6 or not all(0.0 <= x < 1.0 for x in v):
                raise ValueError(f"{name}={list(v)}: need six rates in [0, 1)")
        if not 0.0 <= self.shift < 1.0:
            raise ValueError(f"shift={self.shift}: need a rate in [0, 1)")

    def probabilities(self) -> np.ndarray:
        """(64, 64) ``P[true, observed]`` (rows sum to 1)."""
        miss, add = np.asarray(self.miss), np.asarray(self.add)
        p1 = np.where(BITS == 1, 1.0 - miss, add)  # (64, 6): P(observed dot | true cell)

        def plain(true_rows: np.ndarray) -> np.ndarray:
            q = p1[true_rows]  # (64, 6)
            return np.prod(np.where(BITS[None, :, :] == 1, q[:, None, :], 1.0 - q[:, None, :]), axis=2)

        idx = np.arange(64)
        left = np.array([shift_left(m) for m in idx])
        right = np.array([shift_right(m) for m in idx])
        return (1 - self.shift) * plain(idx) + self.shift / 2 * (plain(left) + plain(right))

    def log_likelihood(self) -> np.ndarray:
        """(64, 64) ``ln P[true, observed]``."""
        return np.log(np.maximum(self.probabilities(), 1e-300))

    def cell_accuracy(self, cells) -> float:
        """Expected fraction of ``cells`` (masks) read right."""
        P = self.probabilities()
        cells = np.asarray(list(cells), int) & 0x3F
        return float(np.mean(P[cells, cells])) if len(cells) else 1.0

    def scaled(self, factor: float) -> CellErrorModel:
        """Every rate × ``factor`` (capped at 0.99)."""
        cap = 0.99
        return CellErrorModel([min(cap, x * factor) for x in self.miss], [min(cap, x * factor) for x in self.add],
                              min(cap, self.shift * factor), dict(self.counts), f"{self.source} ×{factor:.3g}")

    def at_accuracy(self, target: float, cells) -> CellErrorModel:
        """The model scaled so that the expected accuracy over ``cells`` is ``target`` (0 < target ≤ 1)."""
        if not 0.0 < target <= 1.0:
            raise ValueError(f"target cell accuracy {target}: need 0 < target ≤ 1")
        cells = list(cells)
        if target >= 1.0:
            return self.scaled(0.0)
        lo, hi = 0.0, 1.0
        while self.scaled(hi).cell_accuracy(cells) > target:
            hi *= 2
            if hi > 1e6:
                raise ValueError(f"target cell accuracy {target}: this model cannot get that bad")
        for _ in range(60):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if self.scaled(mid).cell_accuracy(cells) > target else (lo, mid)
        return self.scaled((lo + hi) / 2)

    def sample(self, cells, rng: np.random.Generator) -> list[int]:
        """The cells as this reader would report them (trailing blank cells dropped, as the reader does)."""
        P = self.probabilities()
        out = [int(rng.choice(64, p=P[int(m) & 0x3F])) for m in cells]
        while out and out[-1] == 0:
            out.pop()
        return out

    def to_json(self) -> dict:
        """A JSON-able dict (rates and counts)."""
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> CellErrorModel:
        """Inverse of :meth:`to_json` (raises ``ValueError`` naming what is wrong)."""
        try:
            return cls(list(map(float, data["miss"])), list(map(float, data["add"])), float(data["shift"]),
                       dict(data.get("counts", {})), str(data.get("source", "file")))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"cell error model: missing or bad field ({exc}); need miss[6], add[6], shift") from None

    def save(self, path: Path) -> None:
        """Write as JSON, atomically."""
        atomic_write_bytes(Path(path), (json.dumps(self.to_json(), indent=1) + "\n").encode())

    @classmethod
    def load(cls, path: Path) -> CellErrorModel:
        """Read a file written by :meth:`save`."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"decode.error_model={str(path)!r}: no such file (a braille-read output's "
                                    "cell_errors.json)")
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"decode.error_model={str(path)!r}: not JSON ({exc})") from None
        return cls.from_json(data.get("model", data))


def confusion_counts(pairs) -> dict:
    """Counts over ``(truth, read)`` cell sequences (one pair per line); cells compared position by position.

    A truth cell beyond the read sequence counts as read blank; read cells beyond the truth are
    spurious cells (their dots count as additions on blank cells).
    """
    there = np.zeros(6, int)
    missed = np.zeros(6, int)
    absent = np.zeros(6, int)
    added = np.zeros(6, int)
    cells = shifted = wrong = 0
    for truth, read in pairs:
        n = max(len(truth), len(read))
        for k in range(n):
            t = truth[k] if k < len(truth) else 0
            o = read[k] if k < len(read) else 0
            cells += 1
            wrong += t != o
            if t != o and t and o in (shift_left(t), shift_right(t)):
                shifted += 1
                continue
            bt, bo = BITS[t], BITS[o]
            there += bt
            absent += 1 - bt
            missed += (bt == 1) & (bo == 0)
            added += (bt == 0) & (bo == 1)
    return {"cells": cells, "wrong_cells": wrong, "shifted_cells": shifted, "dots_there": there.tolist(),
            "dots_missed": missed.tolist(), "dots_absent": absent.tolist(), "dots_added": added.tolist()}


def fit(pairs, source: str = "") -> CellErrorModel:
    """The model's rates from ``(truth, read)`` pairs: Jeffreys posterior means of the counts."""
    c = confusion_counts(pairs)
    if not c["cells"]:
        raise ValueError("cell error model: no cells to learn from (read at least one validation line)")
    miss = [(k + 0.5) / (n + 1) for k, n in zip(c["dots_missed"], c["dots_there"], strict=True)]
    add = [(k + 0.5) / (n + 1) for k, n in zip(c["dots_added"], c["dots_absent"], strict=True)]
    shift = (c["shifted_cells"] + 0.5) / (c["cells"] + 1)
    return CellErrorModel(miss, add, shift, c, source or "fit")
