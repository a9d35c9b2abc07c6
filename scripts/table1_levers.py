"""Levers towards the paper's Table I on a CPU, measured on one dataset's own test split (issue 16).

    .venv/bin/python scripts/table1_levers.py ceiling outputs/pipeline/collect/dataset
    .venv/bin/python scripts/table1_levers.py diagnose outputs/pipeline/collect/dataset \
        --policy outputs/pipeline/train/policy.pt
    .venv/bin/python scripts/table1_levers.py dots outputs/pipeline/collect/dataset [--size 700 400]
    .venv/bin/python scripts/table1_levers.py train outputs/pipeline/collect/dataset [--variant dense|binary]
        [--size 224 128] [--epochs 6] [--lr 2e-4] [--weight 1.0] [--lambda-q 1.0] [--ema 0] [--wd 1e-4] [--seed 0]

``ceiling``: how much of the quality label an input size keeps. Each test image is resampled to the size
(INTER_AREA) and back to 700 × 400 (bilinear) and re-inspected with the true pose and the plate's dots —
what a classifier that knew where the dots are could read at that size.

``diagnose``: a trained checkpoint's quality head on the training, validation and test splits — ROC AUC (does
it fit what it was trained on?), false acceptances and rejections at τq = 0.8, and which defects the
images it wrongly accepts carry —, its correction head's R² per component over the rejected frames of
each language's plates, and its Table I (:func:`learn.metrics.table1`) on each split, so a
checkpoint trained on another dataset can be scored on this one's test plates.

``dots``: how much of the quality label the dot responses (:mod:`learn.dots`) carry on their own: a logistic
regression on them alone (standardised on the training split, full-batch Adam), fitted on the training split
and scored on the validation and test splits (ROC AUC, F1 and error at τq = 0.8). ``--size`` measures them on
the image resampled to that size (INTER_AREA, as the network's input) instead of the full 700 × 400.

``train``: the CPU profile's recipe (:mod:`learn.train`: group-balanced batches of 16, mirror augmentation,
AdamW with a cosine schedule, the lowest validation joint loss kept, seed 0), scored with
:func:`learn.metrics.table1` on the test split, with one variant:

* ``baseline``: the paper's two heads;
* ``dense``: plus a training-only head on layer 3 (stride 16) that predicts the inspector's verdict on every
  ground-truth dot in the window, as a map (one channel per status: ok, missing, incomplete, merged,
  deformed, not judged; one for spurious blobs; each the share of a 16 × 16-pixel block that the status's
  dots cover), BCE weighted by ``--weight`` — privileged: the deployed policy never has it;
* ``binary``: a second input channel, the share of each input pixel's source pixels above the inspector's
  and the reconstruction's threshold 156 (image-only: the same preprocessing could run on the robot);
* ``template``: a second input channel, the location's *expected* dot grid: every dot position (raised or
  not) of the target line's cells drawn as a disc of the dot's radius where it would lie at the location's
  ideal pose — what the reader knows without reading (the line's cells and the standard's geometry, the
  window it asked for), not the text. The x part of Δu* is the pull towards the asked-for window, which
  one image cannot show; beside the expected grid, an x offset is the local shift between the two.
* ``late``: the same expected grid, seen by the correction head only: the trunk takes the image alone (as
  the paper's), and a small branch compares its layer-2 features (stride 8) with the grid average-pooled
  to that stride (two 3 × 3 convolutions, global average pool: 128 features beside the trunk's 512 for
  the correction head); the quality head sees the trunk's features only.
* ``stem``: the same grid, seen by a small CNN of the correction head's own on the input pair (image, expected
  grid) at the input's resolution — :class:`learn.model.MultiHeadPolicy` with ``grid=True``, what the CPU
  profile trains (``train.expected_grid``); the trunk and the quality head see the image alone.
* ``registration``: the same grid, registered against the image (:func:`learn.model.register_grid`: the
  peak of their normalised cross-correlation over shifts of ±16 px, to a fraction of a pixel): the
  correction head sees the shift along x and y and the peak's height beside the trunk's features.
* ``spatial``: as ``registration``, and the correction head also sees the trunk's last map reduced to 16
  channels and flattened (where in the window a feature lies: top against bottom rows for roll).
* ``stem_q``, ``registration_q``: as ``stem`` / ``registration``, and the quality head sees what the
  correction head sees of the grid too (Linear(512 + 128 or 3, 256)).

``--lambda-q`` weighs the quality term of the joint loss (the paper: λq = λu = 1, "the loss weights …
determined using validation data"); the validation loss that picks the epoch keeps λq = 1. ``--ema D``
keeps an exponential moving average of the weights (and the batch-norm statistics), decay D per step,
and validates and scores the average instead of the last weights. ``--wd``: AdamW's weight decay.

Prints one JSON line. Results: docs/results.md, "Levers measured towards the paper's Table I".
"""

from __future__ import annotations

import argparse
import json
import math
import time

import cv2
import numpy as np
import pyarrow as pa
import torch
import torch.nn.functional as F  # noqa: N812 - the usual alias
from torch import nn

from expert.dataset import DATA_FILE, DEFECT_NAMES, BrailleDataset, decode_images
from learn.data import GroupBalancedSampler, TactileDataset, flip_batch, location_grids
from learn.dots import THRESHOLD as DOT_THRESHOLD
from learn.dots import measure
from learn.grid import dot_positions
from learn.loss import multi_head_loss
from learn.metrics import f1_and_error, precision_recall, table1
from learn.model import GRID_FEATURES, REGISTRATION_FEATURES, MultiHeadPolicy, register_grid
from learn.train import normaliser, predict
from twin.inspector import Inspector

STATUSES = ("ok", "missing", "incomplete", "merged", "deformed", "not_judged", "spurious")
COMPONENTS = ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"]
THRESHOLD = 156


def _split_rows(ds: BrailleDataset, split: str):
    t = ds.frames.filter(pa.array(np.array(ds.frames.column("split").to_pylist()) == split))
    return (decode_images(t, str(ds.root / DATA_FILE)), np.array(t.column("sim.T_PS").to_pylist()).reshape(-1, 4, 4),
            t.column("line").to_pylist(), t.column("plate_id").to_pylist(),
            np.array(t.column("quality").to_pylist()) > 0.5)


def ceiling(path: str) -> dict:
    """The inspector's agreement with q* on test images resampled to each input size and back."""
    ds = BrailleDataset(path)
    plates, insp = ds.plates(), Inspector()
    imgs, T, lines, pids, q = _split_rows(ds, "test")
    out = {}
    for w, h in [(700, 400), (448, 256), (350, 200), (224, 128), (160, 96)]:
        ok = [insp.inspect(im if w == 700 else cv2.resize(cv2.resize(im, (w, h), interpolation=cv2.INTER_AREA),
                                                          (700, 400), interpolation=cv2.INTER_LINEAR),
                           plates[pids[i]], T[i], lines[i]).acceptable for i, im in enumerate(imgs)]
        ok = np.array(ok)
        tp, fp, fn = int((ok & q).sum()), int((ok & ~q).sum()), int((~ok & q).sum())
        out[f"{w}x{h}"] = {"agree_pct": round(100 * float((ok == q).mean()), 1),
                           "f1": round(200 * tp / (2 * tp + fp + fn), 1), "false_acceptances": fp,
                           "false_rejections": fn}
    return {"test_images": len(q), "inspector_on_resampled": out}


def diagnose(path: str, policy: str) -> dict:
    """The checkpoint's quality head on the train and test splits (module docstring)."""
    from learn import checkpoint
    from learn.model import deployed_policy

    ck = checkpoint.load(policy)
    grid = bool(ck.get("expected_grid", False))
    model = deployed_policy(ck)
    ds = BrailleDataset(path)
    plates = ds.plates() if grid else None
    out = {}
    for split in [name for name in ("train", "validation", "test") if name in ds.info["splits"]]:
        arrays = ds.split(split)
        data = TactileDataset(arrays, list(ck["components"]), tuple(ck["input_size"]), plates, ds.window_mm(),
                              bool(ck.get("quality_dots", False)), bool(ck.get("pose_dots", False)))
        q_hat, du_hat = predict(model, data, np.asarray(ck["s"], np.float32), "cpu")
        target, rejected = data.action.numpy(), ~(arrays.quality > 0.5)
        by_language = {}
        for lang in sorted({p[:2] for p in arrays.plate_id.tolist()}):  # en…, zh…: the plate ids' prefix
            m = rejected & np.char.startswith(arrays.plate_id.astype(str), lang)
            by_language[lang] = {"rejected": int(m.sum())} | {
                c: round(float(1 - ((target[m, k] - du_hat[m, k]) ** 2).sum()
                               / max(((target[m, k] - target[m, k].mean()) ** 2).sum(), 1e-12)), 3)
                for k, c in enumerate(ck["components"])}
        y, accepted = arrays.quality > 0.5, q_hat >= 0.8
        wrong = accepted & ~y
        only = (arrays.defects > 0).sum(1) == 1
        out[split] = {"images": len(y), "roc_auc": precision_recall(q_hat, y)["roc_auc"],
                      "table1": table1(q_hat, data.quality.numpy(), du_hat, data.action.numpy(),
                                       list(ck["components"]), 0.8),
                      "r2_rejected_by_language": by_language,
                      "false_acceptances": int(wrong.sum()), "false_rejections": int((~accepted & y).sum()),
                      "rejected_by_defect": {n: {"rejected": int((~y & (arrays.defects[:, k] > 0)).sum()),
                                                 "only_this": int((~y & only & (arrays.defects[:, k] > 0)).sum()),
                                                 "accepted_by_policy": int((wrong & (arrays.defects[:, k] > 0)).sum()),
                                                 "only_this_accepted": int((wrong & only
                                                                            & (arrays.defects[:, k] > 0)).sum())}
                                             for k, n in enumerate(DEFECT_NAMES)}}
    return out


def dots_alone(path: str, size: tuple[int, int]) -> dict:
    """A logistic regression on the dot responses alone (module docstring)."""
    ds = BrailleDataset(path)
    plates, window = ds.plates(), ds.window_mm()
    feats, labels = {}, {}
    for split in ("train", "validation", "test"):
        arrays = ds.split(split)
        data = TactileDataset(arrays, COMPONENTS, (224, 128), plates, window)
        shift = register_grid(data.images).numpy() * np.array([size[0] / 224, size[1] / 128, 1.0])
        rows = []
        for i, im in enumerate(arrays.images):
            small = im if tuple(size) == (700, 400) else cv2.resize(im, tuple(size), interpolation=cv2.INTER_AREA)
            u, v, ru, rv = dot_positions(plates[arrays.plate_id[i]], int(arrays.line[i]), float(arrays.x_mm[i]),
                                         tuple(size), window)
            rows.append(measure(small > DOT_THRESHOLD, u + shift[i, 0], v + shift[i, 1], ru, rv))
        feats[split], labels[split] = np.stack(rows), arrays.quality > 0.5
    mu, sd = feats["train"].mean(0), feats["train"].std(0) + 1e-6
    torch.manual_seed(0)
    x = torch.from_numpy((feats["train"] - mu) / sd).float()
    y = torch.from_numpy(labels["train"].astype(np.float32))
    head = nn.Linear(x.shape[1], 1)
    opt = torch.optim.Adam(head.parameters(), 1e-2)
    for _ in range(2000):
        opt.zero_grad()
        F.binary_cross_entropy_with_logits(head(x).squeeze(-1), y).backward()
        opt.step()
    out = {"size": list(size)}
    for split in ("train", "validation", "test"):
        with torch.no_grad():
            q = torch.sigmoid(head(torch.from_numpy((feats[split] - mu) / sd).float()).squeeze(-1)).numpy()
        f1, err = f1_and_error(q, labels[split].astype(np.float64), 0.8)
        out[split] = {"images": len(q), "roc_auc": precision_recall(q, labels[split])["roc_auc"],
                      "f1": round(f1, 2), "error": round(err, 2)}
    return out


def dense_targets(ds: BrailleDataset, split: str, size: tuple[int, int]) -> torch.Tensor:
    """(N, 7, h/16, w/16): the share of each 16 × 16 block of the input covered by dots of each status."""
    plates, insp = ds.plates(), Inspector()
    imgs, T, lines, pids, _q = _split_rows(ds, split)
    w, h = size
    sx, sy = w / insp.W, h / insp.H
    out = np.zeros((len(imgs), len(STATUSES), h // 16, w // 16), np.float32)
    for i, im in enumerate(imgs):
        plate = plates[pids[i]]
        ins = insp.inspect(im, plate, T[i], lines[i])
        canvas = np.zeros((len(STATUSES), h, w), np.uint8)
        r = plate.geometry.dot_radius_mm
        axes = (round(r / insp.px * sx * 16), round(r / insp.py * sy * 16))
        for d in ins.dots:
            if d.visibility != "outside":
                c = STATUSES.index(d.status if d.status in STATUSES else "not_judged")
                cv2.ellipse(canvas[c], (round(d.u * sx * 16), round(d.v * sy * 16)), axes, 0, 0, 360, 1, -1, shift=4)
        for u, v, area in ins.spurious_blobs:
            cv2.circle(canvas[-1], (round(u * sx * 16), round(v * sy * 16)),
                       max(1, round(math.sqrt(area / math.pi) * sx * 16)), 1, -1, shift=4)
        out[i] = canvas.reshape(len(STATUSES), h // 16, 16, w // 16, 16).mean(axis=(2, 4))
    return torch.from_numpy(out)


class DensePolicy(MultiHeadPolicy):
    """The policy plus a training-only dense head on layer 3 (``forward`` is the deployed policy's)."""

    def __init__(self, in_channels: int, grid: bool = False, grid_branch: str = "stem"):
        super().__init__(len(COMPONENTS), in_channels=in_channels, pretrained=None, grid=grid, grid_branch=grid_branch)
        self.dense = nn.Sequential(nn.Conv2d(256, 64, 3, padding=1), nn.ReLU(inplace=True),
                                   nn.Conv2d(64, len(STATUSES), 1))

    def forward_dense(self, x: torch.Tensor):
        """Quality logits, normalised corrections and the dense head's logits (B, 7, h/16, w/16)."""
        if self.grid:  # the library's expected-grid policy (variant stem): no dense head
            return (*self.forward(x), None)
        t = self.trunk
        x3 = t.layer3(t.layer2(t.layer1(t.maxpool(t.relu(t.bn1(t.conv1(x)))))))
        f = torch.flatten(t.avgpool(t.layer4(x3)), 1)
        return self.quality(f).squeeze(-1), self.correction(f), self.dense(x3)


class LatePolicy(DensePolicy):
    """:class:`DensePolicy` whose correction head also sees a branch comparing layer 2 with the expected grid."""

    def __init__(self):
        super().__init__(1)
        self.offset = nn.Sequential(nn.Conv2d(129, 128, 3, padding=1), nn.ReLU(inplace=True),
                                    nn.Conv2d(128, 128, 3, stride=2, padding=1), nn.ReLU(inplace=True),
                                    nn.AdaptiveAvgPool2d(1), nn.Flatten())
        self.correction = nn.Sequential(nn.Linear(512 + 128, 256), nn.ReLU(inplace=True),
                                        nn.Linear(256, len(COMPONENTS)))

    def forward(self, x: torch.Tensor):
        """Quality logits and normalised corrections of (image, expected grid) inputs (B, 2, h, w)."""
        q, c, _ = self.forward_dense(x)
        return q, c

    def forward_dense(self, x: torch.Tensor):
        """As :meth:`forward`, and ``None`` for the dense head this variant does not train."""
        t, image, grid = self.trunk, x[:, :1], x[:, 1:]
        x2 = t.layer2(t.layer1(t.maxpool(t.relu(t.bn1(t.conv1(image))))))
        f = torch.flatten(t.avgpool(t.layer4(t.layer3(x2))), 1)
        g = F.adaptive_avg_pool2d(grid, x2.shape[-2:])
        o = self.offset(torch.cat([x2, g], 1))
        return self.quality(f).squeeze(-1), self.correction(torch.cat([f, o], 1)), None


class GridQualityPolicy(DensePolicy):
    """A grid policy whose quality head also sees what its correction head sees of the expected grid."""

    def __init__(self, grid_branch: str = "stem"):
        super().__init__(1, grid=True, grid_branch=grid_branch)
        extra = GRID_FEATURES if grid_branch == "stem" else REGISTRATION_FEATURES
        self.quality = nn.Sequential(nn.Linear(512 + extra, 256), nn.ReLU(inplace=True), nn.Linear(256, 1))

    def forward(self, x: torch.Tensor):
        """Quality logits and normalised corrections of (image, expected grid) inputs (B, 2, h, w)."""
        _features, both = self._heads_in(x)
        return self.quality(both).squeeze(-1), self.correction(both)


class SpatialPolicy(DensePolicy):
    """The ``registration`` policy whose correction head also sees layer 4's map, not only its average.

    A 1 × 1 convolution reduces the trunk's last map (512 × h/32 × w/32) to 16 channels, flattened beside
    the pooled features and the registration: where in the window a feature lies (top rows against bottom
    rows for roll, left against right for pitch) survives the pooling. The quality head is the paper's.
    """

    def __init__(self, size: tuple[int, int]):
        super().__init__(1, grid=True, grid_branch="registration")
        self.where = nn.Sequential(nn.Conv2d(512, 16, 1), nn.ReLU(inplace=True), nn.Flatten())
        cells = 16 * (size[0] // 32) * (size[1] // 32)
        self.correction = nn.Sequential(nn.Linear(512 + REGISTRATION_FEATURES + cells, 256), nn.ReLU(inplace=True),
                                        nn.Linear(256, len(COMPONENTS)))

    def forward(self, x: torch.Tensor):
        """Quality logits and normalised corrections of (image, expected grid) inputs (B, 2, h, w)."""
        t = self.trunk
        m = t.layer4(t.layer3(t.layer2(t.layer1(t.maxpool(t.relu(t.bn1(t.conv1(x[:, :1]))))))))
        f = torch.flatten(t.avgpool(m), 1)
        return self.quality(f).squeeze(-1), self.correction(torch.cat([f, register_grid(x), self.where(m)], 1))


def train_variant(path: str, variant: str, size: tuple[int, int], epochs: int, lr: float, weight: float,
                  seed: int = 0, lambda_q: float = 1.0, ema: float = 0.0, wd: float = 1e-4) -> dict:
    """Train one variant with the CPU profile's recipe and score it on the test split (module docstring)."""
    t0 = time.perf_counter()
    torch.manual_seed(seed)
    ds = BrailleDataset(path)
    arrays = {s: ds.split(s) for s in ("train", "validation", "test")}
    data = {s: TactileDataset(a, COMPONENTS, size) for s, a in arrays.items()}
    if variant == "binary":
        for s, d in data.items():
            b = np.stack([cv2.resize((im > THRESHOLD).astype(np.float32), size, interpolation=cv2.INTER_AREA)
                          for im in arrays[s].images])[:, None]
            d.images = torch.cat([d.images, torch.from_numpy(b)], 1)
    if variant in ("template", "late", "stem", "stem_q", "registration", "registration_q", "spatial"):
        plates = ds.plates()
        for s, d in data.items():
            d.images = torch.cat([d.images, torch.from_numpy(location_grids(arrays[s], plates, size))], 1)
    targets = dense_targets(ds, "train", size) if variant == "dense" else None
    model = (LatePolicy() if variant == "late" else DensePolicy(1, grid=True) if variant == "stem"
             else GridQualityPolicy() if variant == "stem_q"
             else GridQualityPolicy("registration") if variant == "registration_q"
             else SpatialPolicy(size) if variant == "spatial"
             else DensePolicy(1, grid=True, grid_branch="registration") if variant == "registration"
             else DensePolicy(2 if variant in ("binary", "template") else 1))
    model = model.to(memory_format=torch.channels_last)
    average = torch.optim.swa_utils.AveragedModel(
        model, multi_avg_fn=torch.optim.swa_utils.get_ema_multi_avg_fn(ema), use_buffers=True) if ema else None
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=wd)
    s_np = normaliser(ds, COMPONENTS)
    s = torch.from_numpy(s_np)
    tr, val = data["train"], data["validation"]
    sampler = GroupBalancedSampler(tr.quality.numpy(), tr.groups, 16, seed)
    flips = torch.Generator().manual_seed(seed)
    best, best_state, best_epoch = math.inf, None, 0
    for epoch in range(epochs):
        model.train()
        sampler.set_epoch(epoch)
        batches = list(sampler)
        for b, idx in enumerate(batches):
            for group in opt.param_groups:
                group["lr"] = lr * 0.5 * (1 + math.cos(math.pi * (epoch + b / len(batches)) / epochs))
            img, q, du = tr[idx]
            same = torch.Generator()
            same.set_state(flips.get_state())
            img, du, _ = flip_batch(img, du, COMPONENTS, flips)
            q_logit, pred, dense = model.forward_dense(img.contiguous(memory_format=torch.channels_last))
            loss = multi_head_loss(q_logit, pred, q, du, s, lambda_q=lambda_q)[0]
            if targets is not None:  # the maps mirrored with their images: the same draws as flip_batch's
                tgt = targets[idx].clone()
                for dim in (-1, -2):
                    pick = torch.rand(len(tgt), generator=same) < 0.5
                    if pick.any():
                        tgt[pick] = tgt[pick].flip(dim)
                loss = loss + weight * F.binary_cross_entropy_with_logits(dense, tgt)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            if average is not None:
                average.update_parameters(model)
        judged = model if average is None else average.module
        judged.eval()
        total = 0.0
        with torch.no_grad():
            for a in range(0, len(val), 32):
                idx = list(range(a, min(a + 32, len(val))))
                img, q, du = val[idx]
                q_logit, pred = judged(img.contiguous(memory_format=torch.channels_last))
                total += float(multi_head_loss(q_logit, pred, q, du, s)[0]) * len(idx)
        if total / len(val) < best:
            best, best_epoch = total / len(val), epoch + 1
            best_state = {k: v.clone() for k, v in judged.state_dict().items()}
    model.load_state_dict(best_state)
    test = data["test"]
    q_hat, du_hat = predict(model, test, s_np, "cpu")
    r = table1(q_hat, test.quality.numpy(), du_hat, test.action.numpy(), COMPONENTS, 0.8)
    return {"variant": variant, "size": list(size), "epochs": epochs, "lr": lr, "weight": weight, "seed": seed,
            "lambda_q": lambda_q, "ema": ema, "wd": wd,
            "best_epoch": best_epoch, "train_images": len(tr), "quality_f1": r["quality_f1"],
            "quality_error": r["quality_error"], "roc_auc": r["quality_pr"]["roc_auc"], "pos_mae_mm": r["pos_mae_mm"],
            "roll_mae_deg": r["roll_mae_deg"], "pitch_mae_deg": r["pitch_mae_deg"], "mean_r2": r["mean_r2"],
            "r2": {c: v["r2"] for c, v in r["per_component"].items()}, "seconds": round(time.perf_counter() - t0)}


def main() -> None:
    """Command line (module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("what", choices=["ceiling", "diagnose", "dots", "train"])
    p.add_argument("dataset")
    p.add_argument("--variant", default="baseline",
                   choices=["baseline", "dense", "binary", "template", "late", "stem", "stem_q", "registration",
                            "registration_q", "spatial"])
    p.add_argument("--size", type=int, nargs=2, default=None, help="train: 224 128; dots: 700 400")
    p.add_argument("--epochs", type=int, default=6)
    p.add_argument("--lr", type=float, default=2e-4)
    p.add_argument("--weight", type=float, default=1.0)
    p.add_argument("--lambda-q", type=float, default=1.0)
    p.add_argument("--ema", type=float, default=0.0, help="decay of the weights' moving average per step (0: none)")
    p.add_argument("--wd", type=float, default=1e-4, help="AdamW's weight decay")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--policy", default="outputs/pipeline/train/policy.pt", help="diagnose: the checkpoint")
    a = p.parse_args()
    a.size = a.size or ([700, 400] if a.what == "dots" else [224, 128])
    if a.what == "dots":
        result = dots_alone(a.dataset, tuple(a.size))
    elif a.size[0] % 16 or a.size[1] % 16:
        raise SystemExit(f"--size {a.size}: both must be multiples of 16 (the dense head's blocks)")
    elif a.what == "ceiling":
        result = ceiling(a.dataset)
    elif a.what == "diagnose":
        result = diagnose(a.dataset, a.policy)
    else:
        result = train_variant(a.dataset, a.variant, tuple(a.size), a.epochs, a.lr, a.weight, a.seed, a.lambda_q,
                               a.ema, a.wd)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
