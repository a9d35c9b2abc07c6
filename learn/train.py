"""Training and offline evaluation of the Multi-Head policy (paper §IV-B, Table I).

AdamW with the configured learning rate and weight decay; group-balanced mini-batches; the joint
loss of :mod:`learn.loss`; after every epoch the *validation joint loss* over all validation frames
decides the checkpoint kept as ``policy.pt`` (lowest wins). ``last.pt`` holds the latest epoch for
resuming. A non-finite loss stops training with a message naming the epoch, the batch and its
frames. Table I is computed on the test split with ``policy.pt``.
"""

from __future__ import annotations

import csv
import json
import logging
import math
import platform
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias
from torch.optim.swa_utils import update_bn
from tqdm import tqdm

from common.io import atomic_write_json, sha256
from common.stamp import STAMP, claim, config_hash, differences, fingerprint
from expert.dataset import DEFECT_NAMES, POSE_NAMES, BrailleDataset
from learn import checkpoint
from learn.config import TrainAppConfig, TrainConfig
from learn.data import GroupBalancedSampler, TactileDataset, flip_batch
from learn.loss import multi_head_loss
from learn.metrics import table1, table1_intervals, table1_markdown
from learn.model import MultiHeadPolicy

log = logging.getLogger(__name__)


def resolve_device(name: str) -> torch.device:
    """``auto`` → CUDA when available, else CPU."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError(f"train.device={name!r}: CUDA is not available on this machine")
    return torch.device(name)


def normaliser(ds: BrailleDataset, components: list[str]) -> np.ndarray:
    """The paper's s for the chosen components (a zero std — e.g. yaw — becomes 1)."""
    s = ds.normaliser_s[[POSE_NAMES.index(c) for c in components]].astype(np.float32)
    return np.where(s > 1e-9, s, 1.0).astype(np.float32)


def _batches(dataset: TactileDataset, batch_size: int):
    for a in range(0, len(dataset), batch_size):
        idx = list(range(a, min(a + batch_size, len(dataset))))
        yield idx


def _on(t: torch.Tensor | None, device) -> torch.Tensor | None:
    return None if t is None else t.to(device)


def evaluate_loss(model, dataset: TactileDataset, s: torch.Tensor, cfg: TrainConfig, device) -> tuple[float, ...]:
    """Mean joint loss (and its terms) over every frame of a split, weighted by batch size."""
    model.eval()
    tot = np.zeros(3)
    n = 0
    with torch.no_grad():
        for idx in _batches(dataset, cfg.batch_size * 2):
            img, q, du = (t.to(device) for t in dataset[idx])
            q_logit, pred = model(img, _on(dataset.dots_of(idx), device))
            losses = multi_head_loss(q_logit, pred, q, du, s, cfg.beta, cfg.lambda_q, cfg.lambda_u)
            tot += np.array([float(v) for v in losses]) * len(idx)
            n += len(idx)
    return tuple(tot / max(n, 1))


def predict(model, dataset: TactileDataset, s: np.ndarray, device, batch_size: int = 32) -> tuple[np.ndarray, ...]:
    """``q̂`` (N,) and ``Δû`` (N, K) in mm/deg."""
    model.eval()
    qs, us = [], []
    with torch.no_grad():
        for idx in _batches(dataset, batch_size):
            q_logit, pred = model(dataset[idx][0].to(device), _on(dataset.dots_of(idx), device))
            qs.append(torch.sigmoid(q_logit).cpu().numpy())
            us.append(pred.cpu().numpy() * s)
    K = len(s)
    return (np.concatenate(qs) if qs else np.zeros(0), np.concatenate(us) if us else np.zeros((0, K)))


# training fields a resumed run may change: how long it runs and where (the rest must be the checkpoint's)
RESUMABLE_CHANGES = ("epochs", "device", "threads", "max_batches_per_epoch")


def training_batch(dataset: TactileDataset, idx, cfg: TrainConfig, flips: torch.Generator, device, layout
                   ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
    """Frames ``idx`` as training sees them: images (in ``layout``), q*, Δu*, responses and true offsets.

    On ``device``; the responses (the true contact offsets) ``None`` for a dataset built without them.
    Mirrored with ``train.flip_augment``, the draws from ``flips`` (the offsets' signs as Δu*'s).
    """
    img, q, du = dataset[idx]
    responses = dataset.dots_of(idx)
    error = None if dataset.pose_error is None else dataset.pose_error[idx]
    if cfg.flip_augment:
        names = list(cfg.components)
        if error is not None:  # mirrored with the same draws as Δu*, by the same rule
            du, names = torch.cat([du, error], 1), names + names
        img, du, responses = flip_batch(img, du, names, flips, responses, dataset.parity)
        if error is not None:
            du, error = du[:, : len(cfg.components)], du[:, len(cfg.components) :]
    return (img.to(device).contiguous(memory_format=layout), q.to(device), du.to(device), _on(responses, device),
            _on(error, device))


class _WithResponses(torch.nn.Module):
    """The policy called on ``{"image", "responses"}``: :func:`update_bn` hands each batch to the model whole."""

    def __init__(self, model: torch.nn.Module):
        super().__init__()
        self.model = model

    def forward(self, batch: dict) -> tuple[torch.Tensor, torch.Tensor]:
        return self.model(batch["image"], batch["responses"])


def precise_bn_statistics(model, dataset: TactileDataset, cfg: TrainConfig, seed: int, device, layout) -> None:
    """Recompute every batch norm's statistics of ``model`` over ``dataset`` (``train.precise_bn``).

    One pass in the training's batches and mirroring (seeded by ``seed``), averaged over all of them
    (:func:`torch.optim.swa_utils.update_bn`), in place of the running averages, which weigh the last ≈ 10
    batches of a still-moving network. Deterministic for a dataset, config and seed; ``model`` ends in eval mode.
    """
    flips = torch.Generator().manual_seed(seed * 1000 + 999_983)
    sampler = GroupBalancedSampler(dataset.quality.numpy(), dataset.groups, cfg.batch_size, seed)
    sampler.set_epoch(cfg.epochs)  # an order of its own, drawn like an epoch's

    def batches():
        for idx in sampler:
            img, _, _, responses, _ = training_batch(dataset, idx, cfg, flips, device, layout)
            yield {"image": img, "responses": responses}

    with torch.no_grad():
        update_bn(batches(), _WithResponses(model))
    model.eval()


def dataset_id(dataset: str | Path) -> str:
    """A dataset's identity: the sha256 of its ``meta/checksums.json`` (which covers every data file)."""
    path = Path(dataset) / "meta" / "checksums.json"
    if not path.is_file():
        raise FileNotFoundError(f"dataset={dataset}: no meta/checksums.json (not an exported dataset)")
    return sha256(path)


def train_fingerprint(app: TrainAppConfig, ds_id: str) -> dict:
    """What a training run's outputs depend on (:mod:`common.stamp`): the config and the dataset's identity."""
    return fingerprint(app, exclude=("dataset", "resume", "finetune", "record", "threads"),
                       extra={"dataset_id": ds_id})


def check_resume(ck: dict, app: TrainAppConfig, ds_id: str) -> None:
    """Refuse to continue a checkpoint of another dataset or training config (``finetune=true`` starts anew).

    Raises:
        checkpoint.CheckpointError: naming the fields that differ.
    """
    problems = []
    if ck.get("dataset_id") != ds_id:
        problems.append(f"dataset: checkpoint {str(ck.get('dataset_id'))[:12]}… ({ck.get('dataset')}) vs "
                        f"{ds_id[:12]}… ({app.dataset})")
    # a field added since the checkpoint was written is one its run had at the default (each new input is off)
    recorded = asdict(TrainConfig()) | dict(ck.get("config", {}))
    recorded = {k: v for k, v in recorded.items() if k not in RESUMABLE_CHANGES}
    now = {k: v for k, v in asdict(app.train).items() if k not in RESUMABLE_CHANGES}
    if recorded != now:
        problems.append("train." + differences(recorded, now).replace("; ", "; train."))
    if ck.get("seed", app.seed) != app.seed:
        problems.append(f"seed: {ck.get('seed')} → {app.seed}")
    if problems:
        raise checkpoint.CheckpointError(
            f"resume={app.resume}: that run trained on other data or with another config ({'; '.join(problems)}); "
            "its losses are not comparable with this run's. To start a new run from its weights, add "
            "finetune=true")


def train(app: TrainAppConfig, out: Path) -> dict:
    """Train, keep the best checkpoint, write curves and Table I; returns the result summary."""
    cfg = app.train
    ds_id = dataset_id(app.dataset)
    stamp = train_fingerprint(app, ds_id)
    if app.resume and not app.finetune:  # the checkpoint's own record decides; then this folder continues it
        check_resume(checkpoint.load(app.resume), app, ds_id)
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(out / STAMP, {"stage": "train", "hash": config_hash(stamp), "config": stamp})
    else:
        claim(out, "train", stamp, app.overwrite)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(app.seed)
    device = resolve_device(cfg.device)
    ds = BrailleDataset(app.dataset)
    size = (int(cfg.input_size[0]), int(cfg.input_size[1]))
    plates = ds.plates() if cfg.expected_grid else None  # the expected grid's second channel (learn.grid)
    data = {}
    for split in ("train", "validation", "test"):
        if split in ds.info["splits"]:
            arrays = ds.split(split)
            error = (ds.true_pose_error(arrays, plates) if cfg.aux_pose > 0 and split == "train"
                     else None)  # privileged, training only
            data[split] = TactileDataset(arrays, list(cfg.components), size, plates, ds.window_mm(),
                                         cfg.quality_dots, cfg.pose_dots, error)
    if "train" not in data or len(data["train"]) == 0:
        raise ValueError(f"dataset={app.dataset}: no training frames")
    s_np = normaliser(ds, list(cfg.components))
    s = torch.from_numpy(s_np).to(device)
    # the true offsets' own normaliser: their spread over every training frame (accepted ones too)
    s_pose = (torch.clamp(data["train"].pose_error.std(0), min=1e-6).to(device)
              if data["train"].pose_error is not None else None)
    n_aux = len(DEFECT_NAMES) if cfg.aux_defects > 0 else 0
    model = MultiHeadPolicy(len(cfg.components), pretrained=cfg.pretrained, n_aux=n_aux,
                            grid=cfg.expected_grid, grid_branch=cfg.grid_branch,
                            quality_dots=cfg.quality_dots, image_quality=cfg.quality_dots,
                            pose_dots=cfg.pose_dots, image_correction=cfg.pose_dots,
                            aux_pose=cfg.aux_pose > 0).to(device)
    layout = torch.channels_last if cfg.channels_last else torch.contiguous_format
    model = model.to(memory_format=layout)
    own_rate = {id(p) for p in model.dot_parameters()}
    groups = [{"params": [p for p in model.parameters() if id(p) not in own_rate], "lr_scale": 1.0}]
    if own_rate:  # the heads' dot and pose responses: their own rate (learn.model)
        groups.append({"params": model.dot_parameters(), "lr_scale": float(cfg.dots_lr_scale),
                       "lr": cfg.lr * cfg.dots_lr_scale})
    opt = torch.optim.AdamW(groups, lr=cfg.lr, weight_decay=cfg.weight_decay)
    start, best = 0, math.inf
    history: list[dict] = []
    if app.resume:
        ck = checkpoint.load(app.resume)
        checkpoint.check_compatible(ck, list(cfg.components), list(cfg.input_size), app.resume, cfg.expected_grid,
                                    cfg.grid_branch, cfg.quality_dots, cfg.pose_dots)
        model.load_state_dict(ck["model"])
    if app.resume and app.finetune:  # the weights only: a new run on this dataset, losses its own
        log.info("fine-tuning from the weights of %s (a new run: epoch 1, its own best)", app.resume)
    elif app.resume:
        opt.load_state_dict(ck["optimizer"])
        torch.set_rng_state(ck["rng"]["torch"])
        start, best, history = ck["epoch"] + 1, ck["best_val_loss"], list(ck.get("history", []))
        log.info("resumed from %s at epoch %d", app.resume, start)
        # the best checkpoint so far lives beside the resumed one; carry it over so that a run whose
        # remaining epochs do not improve still ends with its best weights
        best_so_far = Path(app.resume).with_name("policy.pt")
        if best_so_far.is_file() and best_so_far.resolve() != (out / "policy.pt").resolve():
            checkpoint.save(out / "policy.pt", checkpoint.load(best_so_far))
    sampler = GroupBalancedSampler(data["train"].quality.numpy(), data["train"].groups, cfg.batch_size, app.seed)
    recorder = None
    if app.record:
        import rerun as rr

        recorder = rr.RecordingStream("braille-twin", recording_id=f"train-{app.seed}")
        recorder.save(out / "train.rrd")
    meta = {"config": asdict(cfg), "s": s_np.tolist(), "components": list(cfg.components),
            "input_size": list(cfg.input_size), "expected_grid": bool(cfg.expected_grid),
            "grid_branch": cfg.grid_branch if cfg.expected_grid else None, "quality_dots": bool(cfg.quality_dots),
            "pose_dots": bool(cfg.pose_dots),
            "window_mm": list(ds.window_mm()), "versions": {"torch": str(torch.__version__),
                                                              "python": platform.python_version()},
            "pretrained": model.pretrained, "dataset": str(app.dataset), "dataset_id": ds_id, "seed": app.seed,
            "finetuned_from": str(app.resume) if app.resume and app.finetune else None}
    val = data.get("validation")
    flips = torch.Generator().manual_seed(app.seed * 1000 + start)  # augmentation draws, reproducible per run
    span = cfg.schedule_epochs or cfg.epochs  # the cosine's length (train.schedule_epochs)
    for epoch in range(start, cfg.epochs):
        t0 = time.perf_counter()
        model.train()
        sampler.set_epoch(epoch)
        sums, n = np.zeros(3), 0
        batches = list(sampler)
        if cfg.max_batches_per_epoch:
            batches = batches[: cfg.max_batches_per_epoch]
        bar = tqdm(batches, desc=f"epoch {epoch + 1}/{cfg.epochs}", unit="batch", disable=not app.progress)
        for b, idx in enumerate(bar):
            if cfg.schedule == "cosine":  # from lr towards 0 over the schedule's span, per batch (resume-safe)
                for group in opt.param_groups:
                    group["lr"] = group.get("lr_scale", 1.0) * cfg.lr * 0.5 * (
                        1 + math.cos(math.pi * (epoch + b / len(batches)) / span))
            img, q, du, responses, error = training_batch(data["train"], idx, cfg, flips, device, layout)
            q_logit, pred, aux, image_q, image_c, pose = model.forward_train(img, responses)
            loss, l_q, l_u = multi_head_loss(q_logit, pred, q, du, s, cfg.beta, cfg.lambda_q, cfg.lambda_u)
            if image_q is not None:  # the paper's quality head on the trunk alone, training only (learn.model)
                loss = loss + cfg.lambda_q * F.binary_cross_entropy_with_logits(image_q, q)
            if image_c is not None:  # the correction head on the image alone, training only (learn.model)
                loss = loss + cfg.lambda_u * multi_head_loss(q_logit, image_c, q, du, s, cfg.beta)[2]
            if aux is not None:  # privileged: which defects the inspector found (flips keep them)
                loss = loss + cfg.aux_defects * F.binary_cross_entropy_with_logits(
                    aux, data["train"].defects[idx].to(device))
            if pose is not None:  # privileged: the true contact offset of every frame (learn.model)
                loss = loss + cfg.aux_pose * F.smooth_l1_loss(pose, error / s_pose, beta=cfg.beta,
                                                              reduction="none").sum(1).mean()
            if not torch.isfinite(loss):
                raise FloatingPointError(
                    f"non-finite loss {loss.item()} at epoch {epoch + 1}, batch {b} (frames {idx}); lower train.lr "
                    f"(={cfg.lr}) or check the dataset")
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sums += np.array([loss.item(), l_q.item(), l_u.item()]) * len(idx)
            n += len(idx)
            bar.set_postfix(loss=f"{sums[0] / n:.3f}")
        train_losses = sums / max(n, 1)
        val_losses = evaluate_loss(model, val, s, cfg, device) if val is not None and len(val) else train_losses
        row = {"epoch": epoch + 1, "train_loss": float(train_losses[0]), "train_quality": float(train_losses[1]),
               "train_correction": float(train_losses[2]), "val_loss": float(val_losses[0]),
               "val_quality": float(val_losses[1]), "val_correction": float(val_losses[2]),
               "seconds": round(time.perf_counter() - t0, 2)}  # plain floats: the checkpoint is weights_only
        history.append(row)
        log.info("epoch %d: train %.4f val %.4f (%.1f s)", epoch + 1, row["train_loss"], row["val_loss"],
                 row["seconds"])
        if recorder is not None:
            recorder.set_time("epoch", sequence=epoch + 1)
            for key in ("train_loss", "val_loss", "train_quality", "val_quality", "train_correction", "val_correction"):
                recorder.log(f"curves/{key}", __import__("rerun").Scalars(row[key]))
        payload = meta | {"model": model.state_dict(), "optimizer": opt.state_dict(), "epoch": epoch,
                          "best_val_loss": min(best, row["val_loss"]), "history": history,
                          "rng": {"torch": torch.get_rng_state(), "sampler_seed": app.seed}}
        if row["val_loss"] < best:
            best = row["val_loss"]
            checkpoint.save(out / "policy.pt", payload)
        checkpoint.save(out / "last.pt", payload)
    if recorder is not None:
        recorder.flush()
        recorder.disconnect()
    write_curves(history, out)
    # Table I on the held-out test plates with the best checkpoint
    best_ck = checkpoint.load(out / "policy.pt")
    model.load_state_dict(best_ck["model"])
    if cfg.precise_bn and best_ck.get("bn_statistics") != "precise":
        t0 = time.perf_counter()
        precise_bn_statistics(model, data["train"], cfg, app.seed, device, layout)
        log.info("precise batch-norm statistics of epoch %d's weights over the training images (%.1f s)",
                 int(best_ck["epoch"]) + 1, time.perf_counter() - t0)
        best_ck |= {"model": model.state_dict(), "bn_statistics": "precise"}
        checkpoint.save(out / "policy.pt", best_ck)
    test = data.get("test")
    if test is None or len(test) == 0:
        raise ValueError(f"dataset={app.dataset}: no test frames for Table I")
    q_hat, du_hat = predict(model, test, s_np, device)
    result = table1(q_hat, test.quality.numpy(), du_hat, test.action.numpy(), list(cfg.components), cfg.tau_q)
    result["interval_95"] = table1_intervals(q_hat, test.quality.numpy(), du_hat, test.action.numpy(),
                                             list(cfg.components), test.groups, cfg.tau_q, seed=app.seed)
    result |= {"profile": cfg.profile, "best_epoch": int(best_ck["epoch"]) + 1, "epochs": cfg.epochs,
               "input_size": list(cfg.input_size), "device": str(device), "pretrained": model.pretrained,
               "train_images": len(data["train"]), "validation_images": len(val) if val is not None else 0}
    (out / "table1.json").write_text(json.dumps(result, indent=1))
    (out / "table1.md").write_text(table1_markdown(result, cfg.profile))
    write_pr_curve(result["quality_pr"], cfg.tau_q, out)
    return result


def write_pr_curve(pr: dict, tau_q: float, out: Path) -> None:
    """``pr_curve.png``: the quality head's precision against recall over τ, the operating point marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = pr["curve"]
    fig, ax = plt.subplots(figsize=(4.5, 4))
    ax.plot([r["recall"] for r in rows], [r["precision"] for r in rows], "o-", ms=3)
    op = min(rows, key=lambda r: abs(r["tau"] - tau_q))
    ax.plot(op["recall"], op["precision"], "rs", label=f"τq = {op['tau']:.2f}")
    ax.set_xlabel("recall (acceptable images kept)")
    ax.set_ylabel("precision (accepted images that are acceptable)")
    ax.set_title(f"quality head: ROC AUC {pr['roc_auc']}, AP {pr['average_precision']}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "pr_curve.png", dpi=100)
    plt.close(fig)


def write_curves(history: list[dict], out: Path) -> None:
    """``curves.csv`` and ``curves.png``."""
    if not history:
        return
    with open(out / "curves.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(history[0]))
        w.writeheader()
        w.writerows(history)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ep = [h["epoch"] for h in history]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2))
    for ax, key, title in zip(axes, ("loss", "quality", "correction"), ("joint loss", "BCE (quality)",
                                                                      "SmoothL1 (correction)"), strict=True):
        ax.plot(ep, [h[f"train_{key}"] for h in history], "o-", label="train")
        ax.plot(ep, [h[f"val_{key}"] for h in history], "s-", label="validation")
        ax.set_title(title)
        ax.set_xlabel("epoch")
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / "curves.png", dpi=100)
    plt.close(fig)
