"""Offline evaluation metrics (paper Table I), pure numpy.

* ``quality_f1`` / ``quality_error`` (%): the contact is predicted acceptable when q̂ ≥ τq; F1 of the
  *acceptable* class and the misclassification rate over all test images;
* ``pos_mae_mm``: mean absolute error of the position components (x, y, z) of Δû over rejected
  contacts; ``roll_mae_deg`` / ``pitch_mae_deg`` likewise;
* ``mean_r2``: the coefficient of determination of each corrected component over rejected
  contacts, averaged over components.
"""

from __future__ import annotations

import numpy as np

PAPER_TABLE1 = {"quality_f1": 92.8, "quality_error": 5.9, "pos_mae_mm": 0.20, "roll_mae_deg": 0.27,
                "pitch_mae_deg": 0.29, "mean_r2": 0.76}
HIGHER_IS_BETTER = {"quality_f1": True, "quality_error": False, "pos_mae_mm": False, "roll_mae_deg": False,
                    "pitch_mae_deg": False, "mean_r2": True}


def f1_and_error(q_hat: np.ndarray, q_true: np.ndarray, tau: float = 0.8) -> tuple[float, float]:
    """F1 (%) of the acceptable class and classification error (%) at threshold τ."""
    pred = np.asarray(q_hat) >= tau
    true = np.asarray(q_true) >= 0.5
    tp = int((pred & true).sum())
    fp = int((pred & ~true).sum())
    fn = int((~pred & true).sum())
    f1 = 100.0 * 2 * tp / (2 * tp + fp + fn) if (2 * tp + fp + fn) else 0.0
    err = 100.0 * float((pred != true).mean()) if len(true) else 0.0
    return f1, err


def precision_recall(q_hat: np.ndarray, q_true: np.ndarray, taus: np.ndarray | None = None) -> dict:
    """The quality head's threshold trade: precision and recall of the *acceptable* class per τ.

    Precision = 1 − the share of accepted images that are defective (a false acceptance keeps a
    defective image); recall = the share of acceptable images kept (a false rejection costs a
    re-press). Also the area under the ROC curve (ranking quality, threshold-free) and the average
    precision. ``taus`` default 0.05, 0.10, …, 0.95 (τq = 0.8 is the paper's operating point).
    """
    q_hat, true = np.asarray(q_hat, np.float64), np.asarray(q_true) >= 0.5
    taus = np.round(np.arange(0.05, 0.951, 0.05), 2) if taus is None else np.asarray(taus)
    rows = []
    for tau in taus:
        pred = q_hat >= tau
        tp, fp, fn = int((pred & true).sum()), int((pred & ~true).sum()), int((~pred & true).sum())
        rows.append({"tau": float(tau), "precision": round(tp / (tp + fp), 4) if tp + fp else 1.0,
                     "recall": round(tp / (tp + fn), 4) if tp + fn else 0.0, "false_acceptances": fp,
                     "false_rejections": fn})
    n_pos, n_neg = int(true.sum()), int((~true).sum())
    auc = ap = None
    if n_pos and n_neg:
        order = np.argsort(q_hat, kind="stable")
        ranks = np.empty(len(q_hat))
        ranks[order] = np.arange(1, len(q_hat) + 1)
        for v in np.unique(q_hat):  # ties share their mean rank
            tied = q_hat == v
            ranks[tied] = ranks[tied].mean()
        auc = round(float((ranks[true].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg)), 4)
        desc = np.argsort(-q_hat, kind="stable")
        hits = true[desc]
        prec_at = np.cumsum(hits) / np.arange(1, len(hits) + 1)
        ap = round(float((prec_at * hits).sum() / n_pos), 4)
    return {"curve": rows, "roc_auc": auc, "average_precision": ap}


def r2(pred: np.ndarray, true: np.ndarray) -> float:
    """Coefficient of determination of one component."""
    ss_res = float(((true - pred) ** 2).sum())
    ss_tot = float(((true - true.mean()) ** 2).sum())
    return 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan")


def point_metrics(q_hat: np.ndarray, q_true: np.ndarray, du_pred: np.ndarray, du_true: np.ndarray,
                  components: list[str], tau: float = 0.8) -> dict:
    """The Table I metrics and the per-component MAE and R² (``du_*``: (N, K) mm/deg over ``components``)."""
    f1, err = f1_and_error(q_hat, q_true, tau)
    rej = np.asarray(q_true) < 0.5
    P, T = np.asarray(du_pred)[rej], np.asarray(du_true)[rej]
    pos = [components.index(c) for c in ("x_mm", "y_mm", "z_mm") if c in components]
    out = {"quality_f1": round(f1, 2), "quality_error": round(err, 2)}
    out["pos_mae_mm"] = round(float(np.abs(P[:, pos] - T[:, pos]).mean()), 4) if pos and len(P) else None
    for name, key in (("roll_deg", "roll_mae_deg"), ("pitch_deg", "pitch_mae_deg")):
        out[key] = round(float(np.abs(P[:, components.index(name)] - T[:, components.index(name)]).mean()), 4) \
            if name in components and len(P) else None
    r2s = [r2(P[:, k], T[:, k]) for k in range(P.shape[1])] if len(P) else []
    out["mean_r2"] = round(float(np.nanmean(r2s)), 4) if r2s and not np.all(np.isnan(r2s)) else None
    out["per_component"] = {c: {"mae": round(float(np.abs(P[:, k] - T[:, k]).mean()), 4) if len(P) else None,
                                "r2": None if not r2s or np.isnan(r2s[k]) else round(r2s[k], 4)}
                            for k, c in enumerate(components)}
    return out


def table1(q_hat: np.ndarray, q_true: np.ndarray, du_pred: np.ndarray, du_true: np.ndarray,
           components: list[str], tau: float = 0.8) -> dict:
    """All Table I metrics; ``du_*`` are (N, K) in mm/deg over the components named."""
    out = point_metrics(q_hat, q_true, du_pred, du_true, components, tau)
    out["n_test_images"] = len(q_true)
    out["n_rejected"] = int((np.asarray(q_true) < 0.5).sum())
    out["quality_pr"] = precision_recall(q_hat, q_true)
    return out


TABLE1_KEYS = ("quality_f1", "quality_error", "pos_mae_mm", "roll_mae_deg", "pitch_mae_deg", "mean_r2")


def table1_intervals(q_hat: np.ndarray, q_true: np.ndarray, du_pred: np.ndarray, du_true: np.ndarray,
                     components: list[str], groups: np.ndarray, tau: float = 0.8, n_resamples: int = 1000,
                     level: float = 0.95, seed: int = 0) -> dict:
    """Percentile bootstrap intervals of the Table I metrics over the test *groups* (``{metric: [lo, hi]}``).

    A group's frames are one location's presses and share its plate, text and placement, so they are not
    independent draws: whole groups are resampled with replacement (:func:`scipy.stats.bootstrap`), and
    the interval says how far the metric moves with which locations happened to be tested. It does not
    cover the other plates that could have been chosen, nor the training seed (docs/results.md).
    """
    from scipy.stats import bootstrap

    _, inverse = np.unique(np.asarray(groups), return_inverse=True)
    members = [np.flatnonzero(inverse == g) for g in range(inverse.max() + 1)] if len(inverse) else []
    if len(members) < 2:
        return {k: None for k in TABLE1_KEYS}
    q_hat, q_true, du_pred, du_true = (np.asarray(a) for a in (q_hat, q_true, du_pred, du_true))

    def statistic(sample: np.ndarray) -> np.ndarray:
        rows = np.concatenate([members[int(g)] for g in sample])
        m = point_metrics(q_hat[rows], q_true[rows], du_pred[rows], du_true[rows], components, tau)
        return np.array([np.nan if m[k] is None else m[k] for k in TABLE1_KEYS], float)

    with np.errstate(invalid="ignore", divide="ignore"):
        ci = bootstrap((np.arange(len(members)),), statistic, vectorized=False, n_resamples=n_resamples,
                       confidence_level=level, method="percentile", random_state=np.random.default_rng(seed))
    return {k: None if not np.isfinite([lo, hi]).all() else [round(float(lo), 4), round(float(hi), 4)]
            for k, lo, hi in zip(TABLE1_KEYS, ci.confidence_interval.low, ci.confidence_interval.high, strict=True)}


def table1_markdown(ours: dict, profile: str) -> str:
    """``table1.md``: ours beside the paper's values."""
    names = {"quality_f1": "Quality F1 (%)", "quality_error": "Quality error (%)", "pos_mae_mm": "Pos. MAE (mm)",
             "roll_mae_deg": "Roll MAE (°)", "pitch_mae_deg": "Pitch MAE (°)", "mean_r2": "Mean R²"}
    lines = [f"# Table I — offline evaluation on held-out plates ({profile})", "",
             "| metric | paper | braille-twin | 95 % interval (test groups resampled) | meets the paper |",
             "|---|---|---|---|---|"]
    intervals = ours.get("interval_95") or {}
    for key, label in names.items():
        v, ci = ours.get(key), intervals.get(key)
        meets = "—" if v is None else ("yes" if (v >= PAPER_TABLE1[key] if HIGHER_IS_BETTER[key]
                                                 else v <= PAPER_TABLE1[key]) else "no")
        interval = "—" if ci is None else f"{ci[0]} – {ci[1]}"
        lines.append(f"| {label} | {PAPER_TABLE1[key]} | {'—' if v is None else v} | {interval} | {meets} |")
    lines += ["", f"{ours['n_test_images']} test images ({ours['n_rejected']} rejected)."]
    if intervals:
        lines += ["", "The interval resamples the test groups (locations) with replacement; it does not cover "
                  "another choice of test plates or another training seed (docs/results.md)."]
    pr = ours.get("quality_pr")
    if pr:
        lines += ["", f"Quality head, threshold-free: ROC AUC {pr['roc_auc']}, average precision "
                  f"{pr['average_precision']}. The trade at a few thresholds (τq = 0.8 is the paper's):", "",
                  "| τq | precision | recall | false acceptances | false rejections |", "|---|---|---|---|---|"]
        lines += [f"| {r['tau']:.2f} | {r['precision']:.3f} | {r['recall']:.3f} | {r['false_acceptances']} | "
                  f"{r['false_rejections']} |" for r in pr["curve"] if round(r["tau"] * 20) % 2 == 0 or
                  abs(r["tau"] - 0.8) < 1e-9]
    return "\n".join(lines) + "\n"
