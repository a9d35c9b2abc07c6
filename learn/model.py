"""The paper's Multi-Head policy: a ResNet-18 trunk with a contact-quality head and a pose-correction head.

Shapes (B = batch, H × W = the configured input size, K = number of corrected components)::

    image (B, 1, H, W) float in [0, 1]
      → ResNet-18 trunk with a single-channel first convolution → global average pool → (B, 512)
      → quality head:    Linear(512, 256) → ReLU → Linear(256, 1)  → logit (B,);  q̂ = sigmoid(logit) ∈ [0, 1]
      → correction head: Linear(512, 256) → ReLU → Linear(256, K)  → Δû / s (B, K), normalised by s

With ``grid=True`` (the CPU profile) the input has a second channel, the location's expected dot grid
(:mod:`learn.grid`), and the correction head also sees it, one of two ways (``grid_branch``):

* ``registration`` (the CPU profile): the grid registered against the image, :func:`register_grid` —
  the peak of their normalised cross-correlation over shifts of ±16 px (±1.75 mm at 224 × 128), to a
  fraction of a pixel, with no parameters::

      (image, grid) (B, 2, H, W) → (dx, dy, peak) (B, 3);  correction head: Linear(512 + 3, 256) → ReLU → …

  The shifts are in input pixels (σ ≈ 4 px over the demonstrations' rejected frames): AdamW moves each
  weight by about the learning rate a step, so a feature of unit scale would need larger weights than
  the CPU profile's six epochs at 2e-4 reach (a run with the shifts divided by 16 learnt no x).

* ``stem``: a small CNN of its own on the pair::

      (image, grid) (B, 2, H, W) → [5 × 5 conv stride 4, BN, ReLU] (32) → 2 × [3 × 3 conv stride 2, BN, ReLU]
        (64, 128) → global average pool → (B, 128);  correction head: Linear(512 + 128, 256) → ReLU → …

The trunk sees the image (channel 0) alone, as the paper's; so does the quality head, unless
``quality_dots``: then it also gets what the tactile image shows at the registered dot positions
(:mod:`learn.dots`: parameter-free measurements of the full 700 × 400 image, computed beside the
network and passed in as ``dots``), standardised by a batch norm::

    dots (B, 23) → BatchNorm1d → Linear(23, 256) ──────┐
    trunk features (B, 512) → Linear(512, 256) ─────── + → ReLU → Linear(256, 1) → quality logit

(the first layer on the concatenation, written as two so that the dots' part learns at its own rate,
``train.dots_lr_scale``: fixed measurements need larger weights than six epochs at the trunk's rate
reach, as the registration's shifts did). Training then also fits the paper's image-only quality head
on the trunk (``image_quality``, training only, like ``aux``), so that the trunk keeps learning what the
image says about the contact once the measurements explain the verdict.

With ``pose_dots`` the correction head likewise gets the pose responses (:mod:`learn.dots`: the contact
dots' count, their bright share and grey level as planes over the window, the patches' offset from
their discs — what a tilt or a depth error does to the contacts, per dot rather than summed by the pool),
after the dot responses in ``dots``::

    pose (B, 10) → BatchNorm1d → Linear(10, 256) ─────────────────┐
    (trunk features, registration) (B, 515) → Linear(515, 256) ── + → ReLU → Linear(256, K) → correction

and training fits the correction head on the trunk and the registration alone beside it
(``image_correction``, training only, as ``image_quality``). Measured and not adopted: on the main
job's dataset mean R² fell from 0.738 to 0.726 (docs/results.md), so every profile leaves it off.

The x part of Δu*
(the pull towards the window the location asked for) is not in one image; beside the expected grid it
is the local shift between the two (docs/results.md, "x beside the expected grid"): a correlation
finds it where six epochs of a randomly initialised CNN do not.

The first convolution takes one channel: with ImageNet weights it is the average of the RGB
filters (the paper's choice); otherwise everything is randomly initialised. ImageNet weights
cannot be downloaded here: they are loaded from a local file or the torch hub cache when present.
"""

from __future__ import annotations

import logging
from pathlib import Path

import torch
import torchvision
from torch import nn

from learn.checkpoint import branch_of
from learn.config import GRID_BRANCHES
from learn.dots import DOT_FEATURES, POSE_FEATURES, responses_size

log = logging.getLogger(__name__)
RESNET18_FILE = "resnet18-f37072fd.pth"  # torchvision's ImageNet-1k weights file name (IMAGENET1K_V1)


def find_imagenet_weights(pretrained: str | None) -> Path | None:
    """The weights file to use: ``pretrained`` if it is a path, the torch hub cache for ``"imagenet"``.

    Raises:
        FileNotFoundError: if an explicit path does not exist.
    """
    if pretrained in (None, "", "none"):
        return None
    if pretrained == "imagenet":
        cached = Path(torch.hub.get_dir()) / "checkpoints" / RESNET18_FILE
        return cached if cached.is_file() else None
    path = Path(pretrained)
    if not path.is_file():
        raise FileNotFoundError(f"train.pretrained={pretrained!r}: no such weights file")
    return path


GRID_FEATURES = 128  # the expected-grid branch's features (module docstring)
REGISTRATION_FEATURES = 3  # the registration's shift along x and y and its peak (module docstring)
REGISTRATION_SPAN = 14  # the largest shift searched is a 14th of the input's width: ±1.75 mm of a 24.5 mm window


def registration_radius(width: int) -> int:
    """The largest shift :func:`register_grid` searches, in pixels of an input ``width`` wide (16 at 224)."""
    return max(2, round(width / REGISTRATION_SPAN))


@torch.fx.wrap
def register_grid(x: torch.Tensor) -> torch.Tensor:
    """``(B, 2, H, W)`` → ``(B, 3)``: the shift of the image (channel 0) against the grid (channel 1).

    The normalised cross-correlation of the zero-mean image with the zero-mean grid over every shift of
    up to R = :func:`registration_radius` pixels (FFT, zero-padded: no wrap-around), its peak refined to
    a fraction of a pixel by a parabola through the peak and its neighbours along each axis. Returns
    ``(dx, dy, peak)``: dx, dy in input pixels, positive where the image's dots lie to the right of /
    below the grid's; peak in [-1, 1] (where it is not above 0 — a blank image — dx = dy = 0). No
    parameters; each sample is computed alone.
    """
    radius = registration_radius(x.shape[-1])
    a = x[:, 0].float()
    b = x[:, 1].float()
    a = a - a.mean(dim=(-2, -1), keepdim=True)
    b = b - b.mean(dim=(-2, -1), keepdim=True)
    h, w = a.shape[-2], a.shape[-1]
    size = (h + radius, w + radius)
    c = torch.fft.irfft2(torch.fft.rfft2(a, s=size) * torch.fft.rfft2(b, s=size).conj(), s=size)
    c = torch.roll(c, (radius, radius), (-2, -1))[:, : 2 * radius + 1, : 2 * radius + 1]  # c[dy + R, dx + R]
    c = c / (a.flatten(1).norm(dim=1) * b.flatten(1).norm(dim=1)).clamp_min(1e-6)[:, None, None]
    n = 2 * radius + 1
    flat = c.flatten(1)
    peak, i = flat.max(dim=1)
    iy, ix = i // n, i % n
    rows = torch.arange(len(c), device=c.device)

    def refine(at: torch.Tensor, prev: torch.Tensor, nxt: torch.Tensor, inside: torch.Tensor) -> torch.Tensor:
        curve = prev - 2 * peak + nxt
        step = torch.where(inside & (curve < 0), 0.5 * (prev - nxt) / curve.clamp(max=-1e-12), torch.zeros_like(peak))
        return at.to(peak.dtype) + step

    inside_x, inside_y = (ix > 0) & (ix < n - 1), (iy > 0) & (iy < n - 1)
    dx = refine(ix, c[rows, iy, (ix - 1).clamp(min=0)], c[rows, iy, (ix + 1).clamp(max=n - 1)], inside_x) - radius
    dy = refine(iy, c[rows, (iy - 1).clamp(min=0), ix], c[rows, (iy + 1).clamp(max=n - 1), ix], inside_y) - radius
    found = peak > 0  # a blank image (or grid) matches nothing: no shift rather than the search's corner
    dx, dy = torch.where(found, dx, torch.zeros_like(dx)), torch.where(found, dy, torch.zeros_like(dy))
    return torch.stack([dx, dy, peak], 1).to(x.dtype)


@torch.fx.wrap
def checked_responses(dots: torch.Tensor, n: int) -> torch.Tensor:
    """``dots`` if it holds ``n`` responses per image (a leaf of the traced network: torch.fx.wrap)."""
    if dots.shape[-1] != n:
        raise ValueError(f"dots: this policy's heads see {n} responses per image (learn.dots.dot_responses), "
                         f"got shape {tuple(dots.shape)}")
    return dots


def stem_branch() -> nn.Sequential:
    """The correction head's own small CNN on (image, expected grid): (B, 2, H, W) → (B, 128)."""
    layers, c_in = [], 2
    for c_out, k, stride in ((32, 5, 4), (64, 3, 2), (GRID_FEATURES, 3, 2)):  # stride 4 first: cheap at full size
        layers += [nn.Conv2d(c_in, c_out, k, stride=stride, padding=k // 2, bias=False), nn.BatchNorm2d(c_out),
                   nn.ReLU(inplace=True)]
        c_in = c_out
    return nn.Sequential(*layers, nn.AdaptiveAvgPool2d(1), nn.Flatten())


class MultiHeadPolicy(nn.Module):
    """``forward(x (B,C,H,W)) → (quality logit (B,), normalised correction (B, K))``.

    C is 1 (the tactile image) or, with ``grid=True``, 2 (the image and the location's expected grid).
    """

    def __init__(self, n_components: int = 5, in_channels: int = 1, pretrained: str | None = None, hidden: int = 256,
                 n_aux: int = 0, grid: bool = False, grid_branch: str = "registration", quality_dots: bool = False,
                 image_quality: bool = False, pose_dots: bool = False, image_correction: bool = False,
                 aux_pose: bool = False):
        super().__init__()
        if grid and grid_branch not in GRID_BRANCHES:
            raise ValueError(f"train.grid_branch={grid_branch!r}: allowed {list(GRID_BRANCHES)}")
        if quality_dots and not grid:
            raise ValueError("quality_dots=True needs grid=True (the responses are measured at the expected grid)")
        if pose_dots and not grid:
            raise ValueError("pose_dots=True needs grid=True (the responses are measured at the expected grid)")
        trunk = torchvision.models.resnet18(weights=None)
        weights = find_imagenet_weights(pretrained)
        if weights is not None:
            state = torch.load(weights, map_location="cpu", weights_only=True)
            trunk.load_state_dict(state)
            log.info("ResNet-18 trunk initialised from ImageNet weights %s", weights)
        else:
            log.info("ResNet-18 trunk randomly initialised (no ImageNet weights%s)",
                     " in the torch hub cache" if pretrained == "imagenet" else "")
        self.pretrained = weights is not None
        old = trunk.conv1  # (64, 3, 7, 7)
        conv1 = nn.Conv2d(in_channels, 64, kernel_size=7, stride=2, padding=3, bias=False)
        if weights is not None:
            with torch.no_grad():  # the paper: RGB filters averaged into one channel
                conv1.weight.copy_(old.weight.mean(dim=1, keepdim=True).repeat(1, in_channels, 1, 1))
        trunk.conv1 = conv1
        trunk.fc = nn.Identity()
        self.trunk = trunk
        self.quality = nn.Sequential(nn.Linear(512, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, 1))
        self.quality_dots = bool(quality_dots)
        # the dot responses are counts and shares of very different scales: standardised, then their part of
        # the quality head's first layer (module docstring)
        self.dots = (nn.Sequential(nn.BatchNorm1d(DOT_FEATURES), nn.Linear(DOT_FEATURES, hidden, bias=False))
                     if self.quality_dots else None)
        self.grid = bool(grid)
        self.grid_branch = grid_branch if self.grid else None
        self.offset = stem_branch() if self.grid_branch == "stem" else None
        extra = {None: 0, "stem": GRID_FEATURES, "registration": REGISTRATION_FEATURES}[self.grid_branch]
        self.correction = nn.Sequential(nn.Linear(512 + extra, hidden), nn.ReLU(inplace=True),
                                        nn.Linear(hidden, n_components))
        self.pose_dots = bool(pose_dots)  # the pose responses' part of the correction head's first layer
        self.pose = (nn.Sequential(nn.BatchNorm1d(POSE_FEATURES), nn.Linear(POSE_FEATURES, hidden, bias=False))
                     if self.pose_dots else None)
        # training only, beside a correction head that sees the pose responses: the correction head on the
        # trunk (and the registration) alone, so that the trunk keeps learning what the image says of the pose
        self.image_correction = (nn.Sequential(nn.Linear(512 + extra, hidden), nn.ReLU(inplace=True),
                                               nn.Linear(hidden, n_components)) if image_correction else None)
        # training only: a head on what the twin knows and an expert cannot see (see forward_train); the
        # deployed policy is built without it (learn.closed_loop.policy drops its weights)
        self.aux = (nn.Sequential(nn.Linear(512, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, n_aux))
                    if n_aux else None)
        # training only: the true contact offset of every frame (accepted ones too), on the correction head's
        # inputs — what the twin knows of the pose and Δu* answers with an expert's noise (learn.train)
        self.aux_pose = (nn.Sequential(nn.Linear(512 + extra, hidden), nn.ReLU(inplace=True),
                                       nn.Linear(hidden, n_components)) if aux_pose else None)
        # training only, beside a quality head that sees the dot responses: the paper's quality head on the
        # trunk alone, so that the trunk keeps learning what the image says about the contact (depth, tilt)
        # once the responses explain the verdict (without it z and roll R² fell by 0.06 and 0.05)
        self.image_quality = (nn.Sequential(nn.Linear(512, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, 1))
                              if image_quality else None)

    def _heads(self, x: torch.Tensor, dots: torch.Tensor | None
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """The correction head's image inputs, the quality logits, the corrections and the trunk's features.

        Shapes (B, 512 + extra), (B,), (B, K) normalised, (B, 512).
        """
        if not self.grid:
            features = self.trunk(x)
            return features, self.quality(features).squeeze(-1), self.correction(features), features
        features = self.trunk(x[:, :1])  # the image alone
        beside = self.offset(x) if self.offset is not None else register_grid(x)
        n_dots = responses_size(self.quality_dots, self.pose_dots)
        if n_dots:
            if dots is None:
                raise ValueError(f"this policy's heads see the dot responses: pass dots (B, {n_dots}) "
                                 f"(learn.dots.dot_responses with quality={self.quality_dots}, pose={self.pose_dots})")
            dots = checked_responses(dots, n_dots)
        if self.quality_dots:
            hidden = self.quality[0](features) + self.dots(dots[:, :DOT_FEATURES])
            q_logit = self.quality[2](self.quality[1](hidden))
        else:
            q_logit = self.quality(features)
        joined = torch.cat([features, beside], 1)
        hidden = self.correction[0](joined)
        if self.pose_dots:
            hidden = hidden + self.pose(dots[:, n_dots - POSE_FEATURES:])
        return joined, q_logit.squeeze(-1), self.correction[2](self.correction[1](hidden)), features

    def dot_parameters(self) -> list[nn.Parameter]:
        """The heads' parts on the dot and pose responses (empty without either): trained at their own rate."""
        return [p for part in (self.dots, self.pose) if part is not None for p in part.parameters()]

    def forward(self, x: torch.Tensor, dots: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Quality logits (B,) and normalised corrections (B, K).

        ``dots``: (B, 23) with ``quality_dots``, (B, 10) with ``pose_dots``, (B, 33) with both (that order).
        """
        _, q_logit, correction, _ = self._heads(x, dots)
        return q_logit, correction

    def forward_train(self, x: torch.Tensor, dots: torch.Tensor | None = None
                      ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None, torch.Tensor | None,
                                 torch.Tensor | None, torch.Tensor | None]:
        """As :meth:`forward`, plus the training-only heads' outputs.

        Those are the auxiliary defects (B, n_aux), the image-only quality (B,), the image-only
        correction (B, K) and the true contact offset (B, K, normalised), each ``None`` without its head.
        """
        joined, q_logit, correction, features = self._heads(x, dots)
        aux = self.aux(features) if self.aux is not None else None
        image_q = self.image_quality(features).squeeze(-1) if self.image_quality is not None else None
        image_c = self.image_correction(joined) if self.image_correction is not None else None
        pose = self.aux_pose(joined) if self.aux_pose is not None else None
        return q_logit, correction, aux, image_q, image_c, pose


# heads the deployed policy is built without
TRAINING_ONLY = ("aux.", "aux_pose.", "image_quality.", "image_correction.")


def deployed_state(state: dict) -> dict:
    """A checkpoint's weights without the training-only heads (what the closed loop runs)."""
    return {k: v for k, v in state.items() if not k.startswith(TRAINING_ONLY)}


def deployed_policy(ck: dict) -> MultiHeadPolicy:
    """The policy a loaded checkpoint holds, as deployed (no privileged head), in eval mode.

    Its inputs follow the checkpoint: the image alone, or with the expected grid seen through the
    branch it was trained with (:func:`learn.checkpoint.branch_of`).
    """
    branch = branch_of(ck)
    model = MultiHeadPolicy(len(ck["components"]), pretrained=None, grid=branch is not None,
                            grid_branch=branch or "registration", quality_dots=bool(ck.get("quality_dots", False)),
                            pose_dots=bool(ck.get("pose_dots", False)))
    model.load_state_dict(deployed_state(ck["model"]))
    return model.eval()
