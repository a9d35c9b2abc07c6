"""Policy throughput (JSON): training images/s, inference ms/image, closed-loop batch-1 latency.

Training at the CPU profile's input size (224 × 128) and at 700 × 400; the closed-loop latency
is preprocessing plus one forward pass of one image.

    .venv/bin/python -m benchmarks.learn [--steps 5] [--compile] [--amp]

``train_224x128_channels_last_plain_registration_stem``: the CPU profile's step (224 × 128, channels-last)
with the paper's two heads on the image, against the profile's model with the expected grid
(``train.expected_grid``: a second input channel) registered against the image (``train.grid_branch``
``registration``, the profile's) and seen by a small CNN of its own (``stem``), in rotating triples.

``--compile`` adds the CPU profile's step (224 × 128, channels-last) eager against ``torch.compile``
(inductor), side by side in alternating pairs, and the first compiled call's cost (compilation).
``--amp`` adds the same step in float32 against mixed precision (``torch.autocast``: bfloat16 on the
CPU, float16 on CUDA) in alternating pairs, and how far mixed precision moves the outputs: the largest
difference of q̂ and of the normalised Δû between the two forward passes of one model on the same
images (a trained policy's q̂ is compared with τq = 0.8, so a difference of 0.01 matters).

Random images and targets (the cost does not depend on the content); batch 16 as in the paper;
CUDA when available, else the CPU with all its cores.
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import torch

from benchmarks.host import host
from learn.data import preprocess
from learn.loss import multi_head_loss
from learn.model import MultiHeadPolicy


def train_rate(size: tuple[int, int], steps: int, device: torch.device, batch: int = 16,
               channels_last: bool = False, compiled: bool = False, first_call: list | None = None,
               amp: bool = False, grid: str | None = None) -> float:
    """Training images/s over ``steps`` steps after a warm-up step (whose seconds go to ``first_call``).

    ``grid``: ``None`` (the image alone) or the expected grid's ``train.grid_branch``.
    """
    model = MultiHeadPolicy(5, grid=grid is not None, grid_branch=grid or "registration").to(device)
    w, h = size
    img = torch.rand(batch, 1 if grid is None else 2, h, w, device=device)
    if channels_last:
        model = model.to(memory_format=torch.channels_last)
        img = img.contiguous(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4, weight_decay=1e-4)
    forward = torch.compile(model) if compiled else model
    q = (torch.rand(batch, device=device) > 0.5).float()
    du = torch.randn(batch, 5, device=device)
    s = torch.ones(5, device=device)
    t_first = time.perf_counter()
    for i in range(steps + 1):
        if i == 1:
            if device.type == "cuda":
                torch.cuda.synchronize()
            t0 = time.perf_counter()
            if first_call is not None:
                first_call.append(round(t0 - t_first, 2))
        _step(forward, opt, img, q, du, s, amp)
    if device.type == "cuda":
        torch.cuda.synchronize()
    return steps * batch / (time.perf_counter() - t0)


def _step(forward, opt, img, q, du, s, amp: bool = False) -> None:
    """One training step of the two heads' loss (under autocast when ``amp``)."""
    with torch.autocast(img.device.type, dtype=_amp_dtype(img.device), enabled=amp):
        ql, pred = forward(img)
        loss, _, _ = multi_head_loss(ql.float(), pred.float(), q, du, s)
    opt.zero_grad()
    loss.backward()
    opt.step()


def _amp_dtype(device: torch.device) -> torch.dtype:
    return torch.float16 if device.type == "cuda" else torch.bfloat16


def amp_deviation(size: tuple[int, int], device: torch.device, batch: int = 16) -> dict:
    """Largest |q̂ − q̂_amp| and |Δû − Δû_amp| (normalised units) of one model's forward on the same images.

    The model is briefly trained (8 steps) first, so that its outputs are not the untrained net's
    near-constant ones.
    """
    torch.manual_seed(0)
    model = MultiHeadPolicy(5).to(device).to(memory_format=torch.channels_last)
    w, h = size
    img = torch.rand(batch, 1, h, w, device=device).contiguous(memory_format=torch.channels_last)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    q = (torch.rand(batch, device=device) > 0.5).float()
    du, s = torch.randn(batch, 5, device=device), torch.ones(5, device=device)
    for _ in range(8):
        _step(model, opt, img, q, du, s)
    model.eval()
    with torch.no_grad():
        ql, pred = model(img)
        with torch.autocast(device.type, dtype=_amp_dtype(device)):
            ql_a, pred_a = model(img)
    dq = (torch.sigmoid(ql) - torch.sigmoid(ql_a.float())).abs().max().item()
    dp = (pred - pred_a.float()).abs().max().item()
    return {"dtype": str(_amp_dtype(device)).replace("torch.", ""), "max_abs_q_hat": round(dq, 5),
            "max_abs_du_normalised": round(dp, 5), "q_hat_range": [round(torch.sigmoid(ql).min().item(), 3),
                                                                  round(torch.sigmoid(ql).max().item(), 3)]}


def inference(size: tuple[int, int], device: torch.device, batch: int, reps: int = 10) -> float:
    model = MultiHeadPolicy(5).to(device).eval()
    w, h = size
    img = torch.rand(batch, 1, h, w, device=device)
    with torch.no_grad():
        model(img)
        t0 = time.perf_counter()
        for _ in range(reps):
            model(img)
        if device.type == "cuda":
            torch.cuda.synchronize()
    return (time.perf_counter() - t0) / reps / batch * 1000


def closed_loop_latency(size: tuple[int, int], device: torch.device, reps: int = 20) -> float:
    model = MultiHeadPolicy(5).to(device).eval()
    raw = np.random.default_rng(0).integers(0, 255, (400, 700), dtype=np.uint8)
    with torch.no_grad():
        model(torch.from_numpy(preprocess(raw, size))[None].to(device))
        t0 = time.perf_counter()
        for _ in range(reps):
            x = torch.from_numpy(preprocess(raw, size))[None].to(device)
            ql, _du = model(x)
            float(torch.sigmoid(ql))
    return (time.perf_counter() - t0) / reps * 1000


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--compile", action="store_true", help="also time torch.compile against eager")
    parser.add_argument("--amp", action="store_true", help="also time mixed precision against float32")
    args = parser.parse_args()
    device = torch.device("cuda" if torch.cuda.is_available() else "cpu")
    cpu_size, full = (224, 128), (700, 400)
    result = {
        "benchmark": "learn", "host": host(), "device": str(device), "torch": str(torch.__version__),
        "threads": torch.get_num_threads(),
        "python": platform.python_version(),
        "train_images_per_s": {"224x128": round(train_rate(cpu_size, args.steps, device), 2),
                               "700x400": round(train_rate(full, max(2, args.steps // 2), device), 2)},
        # the same training step in channels-last layout, measured alternately with the default (3 pairs)
        "train_224x128_default_vs_channels_last": [
            [round(train_rate(cpu_size, args.steps, device, channels_last=cl), 2) for cl in (False, True)]
            for _ in range(3)],
        "train_224x128_channels_last_plain_registration_stem": [
            [round(train_rate(cpu_size, args.steps, device, channels_last=True, grid=g), 2)
             for g in (None, "registration", "stem")] for _ in range(2)],
        "inference_ms_per_image": {"224x128": round(inference(cpu_size, device, 16), 3),
                                   "700x400": round(inference(full, device, 16), 3)},
        "closed_loop_batch1_ms": {"224x128": round(closed_loop_latency(cpu_size, device), 3),
                                  "700x400": round(closed_loop_latency(full, device), 3)},
    }
    if args.compile:
        first: list = []
        result["train_224x128_channels_last_eager_vs_compiled"] = [
            [round(train_rate(cpu_size, args.steps, device, channels_last=True, compiled=c,
                              first_call=first if c else None), 2) for c in (False, True)] for _ in range(2)]
        result["compiled_first_call_s"] = first  # compilation (the first pair), then the cache's cost
    if args.amp:
        result["cpu_capability"] = torch.backends.cpu.get_cpu_capability()
        result["train_224x128_channels_last_fp32_vs_amp"] = [
            [round(train_rate(cpu_size, args.steps, device, channels_last=True, amp=a), 2) for a in (False, True)]
            for _ in range(2)]
        result["amp_output_deviation_224x128"] = amp_deviation(cpu_size, device)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
