"""The trained policy as the closed loop uses it: tactile images in, ``(q̂, Δû)`` out.

Images are evaluated in fixed-size batches of ``batch_size``, the last one padded with zero images.
A convolution's result for one image depends on the batch *size* (the CPU kernels choose their
blocking by it; ≈ 1e-6 differences) but not on the batch's other images or their order, so with a
fixed size an image's ``(q̂, Δû)`` is the same whether it is evaluated alone or beside others: the
closed loop can batch its lines without changing a single press.

For speed the evaluation network is the trained one with each batch norm folded into its convolution
(``torch.fx.experimental.optimization.fuse``, exact up to float rounding) in channels-last layout:
≈ 16 ms per image on one core at 224 × 128, against 23 ms unfused.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.fx.experimental.optimization import fuse

from learn.data import preprocess
from learn.model import MultiHeadPolicy, deployed_state

COMPONENT_INDEX = {"x_mm": 0, "y_mm": 1, "z_mm": 2, "roll_deg": 3, "pitch_deg": 4, "yaw_deg": 5}


class Policy:
    """A trained checkpoint wrapped for the loop: image(s) → (q̂, Δû in mm/deg over 6 components)."""

    def __init__(self, ck: dict, device: str = "cpu", batch_size: int = 8):
        if not 1 <= int(batch_size) <= 1024:
            raise ValueError(f"read.batch_size={batch_size}: need 1..1024")
        self.components = list(ck["components"])
        self.input_size = tuple(ck["input_size"])
        self.s = np.asarray(ck["s"], np.float32)
        self.batch_size = int(batch_size)
        self.device = torch.device(device)
        model = MultiHeadPolicy(len(self.components), pretrained=None).eval()
        model.load_state_dict(deployed_state(ck["model"]))  # the image in, (q̂, Δû) out: no privileged head
        self.model = fuse(model).to(self.device, memory_format=torch.channels_last)
        self._index = [COMPONENT_INDEX[c] for c in self.components]

    def __call__(self, image: np.ndarray) -> tuple[float, np.ndarray]:
        """``(q̂, Δû (6,) mm/deg)`` for one ``(H, W)`` uint8 tactile image (components not learned are 0)."""
        return self.batch([image])[0]

    def batch(self, images: list[np.ndarray]) -> list[tuple[float, np.ndarray]]:
        """``(q̂, Δû)`` for each image, evaluated ``batch_size`` at a time (see the module docstring)."""
        w, h = self.input_size
        out: list[tuple[float, np.ndarray]] = []
        B = self.batch_size
        for start in range(0, len(images), B):
            chunk = images[start:start + B]
            x = np.zeros((B, 1, h, w), np.float32)
            for i, im in enumerate(chunk):
                x[i] = preprocess(im, self.input_size)
            with torch.no_grad():
                xt = torch.from_numpy(x).to(self.device).contiguous(memory_format=torch.channels_last)
                q_logit, pred = self.model(xt)
            q = torch.sigmoid(q_logit).cpu().numpy().astype(np.float64)
            pred = pred.cpu().numpy().astype(np.float64)
            for i in range(len(chunk)):
                du = np.zeros(6)
                du[self._index] = pred[i] * self.s
                out.append((float(q[i]), du))
        return out
