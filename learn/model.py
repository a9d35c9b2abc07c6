"""The paper's Multi-Head policy: a ResNet-18 trunk with a contact-quality head and a pose-correction head.

Shapes (B = batch, H × W = the configured input size, K = number of corrected components)::

    image (B, 1, H, W) float in [0, 1]
      → ResNet-18 trunk with a single-channel first convolution → global average pool → (B, 512)
      → quality head:    Linear(512, 256) → ReLU → Linear(256, 1)  → logit (B,);  q̂ = sigmoid(logit) ∈ [0, 1]
      → correction head: Linear(512, 256) → ReLU → Linear(256, K)  → Δû / s (B, K), normalised by s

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


class MultiHeadPolicy(nn.Module):
    """``forward(image (B,1,H,W)) → (quality logit (B,), normalised correction (B, K))``."""

    def __init__(self, n_components: int = 5, in_channels: int = 1, pretrained: str | None = None, hidden: int = 256,
                 n_aux: int = 0):
        super().__init__()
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
        self.correction = nn.Sequential(nn.Linear(512, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, n_components))
        # training only: a head on what the twin knows and an expert cannot see (see forward_train); the
        # deployed policy is built without it (learn.closed_loop.policy drops its weights)
        self.aux = (nn.Sequential(nn.Linear(512, hidden), nn.ReLU(inplace=True), nn.Linear(hidden, n_aux))
                    if n_aux else None)

    def forward(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Quality logits (B,) and normalised corrections (B, K)."""
        features = self.trunk(image)  # (B, 512)
        return self.quality(features).squeeze(-1), self.correction(features)

    def forward_train(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """As :meth:`forward`, plus the auxiliary head's logits (B, n_aux) (``None`` without one)."""
        features = self.trunk(image)
        aux = self.aux(features) if self.aux is not None else None
        return self.quality(features).squeeze(-1), self.correction(features), aux


def deployed_state(state: dict) -> dict:
    """A checkpoint's weights without the training-only auxiliary head (what the closed loop runs)."""
    return {k: v for k, v in state.items() if not k.startswith("aux.")}
