"""The trained policy as the closed loop uses it: tactile images in, ``(q̂, Δû)`` out.

Images are evaluated in fixed-size batches of ``batch_size``, the last one padded with zero images.
A convolution's result for one image depends on the batch *size* (the CPU kernels choose their
blocking by it; ≈ 1e-6 differences) but not on the batch's other images or their order, so with a
fixed size an image's ``(q̂, Δû)`` is the same whether it is evaluated alone or beside others: the
closed loop can batch its lines without changing a single press.

For speed the evaluation network is the trained one with each batch norm folded into its convolution
(``torch.fx.experimental.optimization.fuse``, exact up to float rounding) in channels-last layout:
≈ 16 ms per image on one core at 224 × 128, against 23 ms unfused.

A checkpoint trained with ``train.expected_grid`` takes each image's location too
(:class:`learn.closed_loop.strategies.Location`: the nominal plate, the line, the ideal pose the
reader asked for): its expected dot grid (:mod:`learn.grid`, drawn once per location and kept) is the
second channel, over the sensing region the checkpoint was trained on. One trained with
``train.quality_dots`` (``train.pose_dots``) also gets each image's dot (pose) responses
(:func:`learn.dots.dot_responses`: the full image measured at its location's dot positions, moved by the
registration of the two channels), each image's alone; a padded slot's are zeros.
"""

from __future__ import annotations

import numpy as np
import torch
from torch.fx.experimental.optimization import fuse

from learn.data import preprocess
from learn.dots import dot_responses, responses_size
from learn.grid import expected_grid
from learn.model import deployed_policy, register_grid
from plates.window import DEFAULT_REGION_MM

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
        self.grid = bool(ck.get("expected_grid", False))
        self.quality_dots = bool(ck.get("quality_dots", False))
        self.pose_dots = bool(ck.get("pose_dots", False))
        self.window_mm = tuple(float(v) for v in ck.get("window_mm", DEFAULT_REGION_MM))
        self._grids: dict[tuple, tuple] = {}
        model = deployed_policy(ck)  # the image (and grid) in, (q̂, Δû) out: no privileged head
        self.model = fuse(model).to(self.device, memory_format=torch.channels_last)
        self._index = [COMPONENT_INDEX[c] for c in self.components]

    def __call__(self, image: np.ndarray, location=None) -> tuple[float, np.ndarray]:
        """``(q̂, Δû (6,) mm/deg)`` for one ``(H, W)`` uint8 tactile image (components not learned are 0)."""
        return self.batch([image], None if location is None else [location])[0]

    def expected_grid(self, location) -> np.ndarray:
        """The expected grid of a :class:`~learn.closed_loop.strategies.Location` at the input size (kept)."""
        x_mm = float(location.ideal_T_PS[0, 3])  # the window's centre on the line, in P
        key = (id(location.plate), int(location.line), x_mm)
        got = self._grids.get(key)
        if got is None:  # kept with its plate, so that the plate's id stays its own
            got = self._grids[key] = (location.plate, expected_grid(location.plate, int(location.line), x_mm,
                                                                    self.input_size, self.window_mm))
        return got[1]

    def batch(self, images: list[np.ndarray], locations: list | None = None) -> list[tuple[float, np.ndarray]]:
        """``(q̂, Δû)`` for each image, evaluated ``batch_size`` at a time (see the module docstring).

        ``locations`` (one per image) are needed by a checkpoint trained with the expected grid.
        """
        if self.grid and (locations is None or len(locations) != len(images)):
            raise ValueError("this policy was trained with train.expected_grid: it needs each image's location "
                             f"({len(images)} images, {None if locations is None else len(locations)} locations)")
        w, h = self.input_size
        out: list[tuple[float, np.ndarray]] = []
        B = self.batch_size
        for start in range(0, len(images), B):
            chunk = images[start:start + B]
            x = np.zeros((B, 2 if self.grid else 1, h, w), np.float32)
            for i, im in enumerate(chunk):
                x[i, :1] = preprocess(im, self.input_size)
                if self.grid:
                    x[i, 1] = self.expected_grid(locations[start + i])
            dots = None
            if self.quality_dots or self.pose_dots:
                shift = register_grid(torch.from_numpy(x)).numpy()
                dots = np.zeros((B, responses_size(self.quality_dots, self.pose_dots)), np.float32)
                for i, im in enumerate(chunk):
                    lc = locations[start + i]
                    dots[i] = dot_responses(im, lc.plate, int(lc.line), float(lc.ideal_T_PS[0, 3]), shift[i],
                                            self.input_size, self.window_mm, self.quality_dots, self.pose_dots)
                dots = torch.from_numpy(dots).to(self.device)
            with torch.no_grad():
                xt = torch.from_numpy(x).to(self.device).contiguous(memory_format=torch.channels_last)
                q_logit, pred = self.model(xt, dots)
            q = torch.sigmoid(q_logit).cpu().numpy().astype(np.float64)
            pred = pred.cpu().numpy().astype(np.float64)
            for i in range(len(chunk)):
                du = np.zeros(6)
                du[self._index] = pred[i] * self.s
                out.append((float(q[i]), du))
        return out
