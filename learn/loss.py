"""The paper's joint loss (§IV-B).

``L = λq · BCE(q̂, q*) + λu · (1 / N−) Σ_i (1 − q*_i) Σ_k SmoothL1_β((Δû_ik − Δu*_ik) / s_k)``

with ``N− = max(1, Σ_i (1 − q*_i))``: the correction term only sees rejected samples, and is
averaged over them; inside a sample the SmoothL1 terms of the K components are summed. The
network predicts ``Δû / s`` directly, so the residual is ``pred − Δu*/s``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias


def multi_head_loss(q_logit: torch.Tensor, du_pred_norm: torch.Tensor, q_true: torch.Tensor,
                    du_true: torch.Tensor, s: torch.Tensor, beta: float = 1.0, lambda_q: float = 1.0,
                    lambda_u: float = 1.0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Joint loss and its two terms.

    Args:
        q_logit: (B,) quality logits.
        du_pred_norm: (B, K) predicted corrections divided by s.
        q_true: (B,) q* in {0, 1}.
        du_true: (B, K) Δu* (mm, deg).
        s: (K,) normaliser.
        beta: SmoothL1 β.
        lambda_q: weight of the quality term.
        lambda_u: weight of the correction term.

    Returns:
        ``(total, quality_term, correction_term)``.
    """
    l_q = F.binary_cross_entropy_with_logits(q_logit, q_true)
    rejected = 1.0 - q_true  # (B,)
    n_neg = torch.clamp(rejected.sum(), min=1.0)
    per = F.smooth_l1_loss(du_pred_norm, du_true / s, reduction="none", beta=beta).sum(dim=1)  # (B,)
    l_u = (rejected * per).sum() / n_neg
    return lambda_q * l_q + lambda_u * l_u, l_q, l_u
