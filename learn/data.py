"""Torch datasets over the exported demonstrations, the paper's preprocessing and a group-balanced sampler."""

from __future__ import annotations

import math
from collections.abc import Iterator

import cv2
import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from expert.dataset import POSE_NAMES, BrailleDataset, SplitArrays
from learn.dots import dot_responses, responses_parity, responses_size
from learn.grid import expected_grid
from learn.model import register_grid
from plates.window import DEFAULT_REGION_MM
from twin.sensor import contrast_map


def preprocess(image: np.ndarray, input_size: tuple[int, int]) -> np.ndarray:
    """The paper's preprocessing: 2nd–98th percentile contrast mapping to 8 bits, then resize.

    Args:
        image: ``(H, W)`` uint8 tactile image.
        input_size: ``(width, height)`` of the network input.

    Returns:
        ``(1, h, w)`` float32 in [0, 1].
    """
    mapped = contrast_map(image, 2.0, 98.0, 1.0)
    w, h = input_size
    if mapped.shape != (h, w):
        mapped = cv2.resize(mapped, (w, h), interpolation=cv2.INTER_AREA)
    return (mapped.astype(np.float32) / 255.0)[None]


# Mirroring the image along x_S (its columns) mirrors the contact: Δx and the tilt about y (pitch) and
# about z (yaw) change sign; mirroring along y_S (rows) flips Δy, roll and yaw. Depth and the defect
# labels are symmetric. (u is the TCP pose in B, whose axes are ±S's; a sign flip of an axis commutes.)
FLIP_NEGATES = {"hflip": ("x_mm", "pitch_deg", "yaw_deg"), "vflip": ("y_mm", "roll_deg", "yaw_deg")}


def flip_batch(img: torch.Tensor, du: torch.Tensor, components: list[str], generator: torch.Generator,
               dots: torch.Tensor | None = None, parity: dict | None = None
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Mirror each sample of a batch along x and/or y with probability ½ each, with its correction.

    ``dots``: the samples' responses (:mod:`learn.dots`), mirrored with them by ``parity``
    (``{"hflip": signs, "vflip": signs}``, :attr:`TactileDataset.parity`); the draws do not depend on them.
    Returns the images, corrections and responses (``None`` without).
    """
    img, du = img.clone(), du.clone()
    dots = None if dots is None else dots.clone()
    for kind, dim in (("hflip", -1), ("vflip", -2)):
        pick = torch.rand(len(img), generator=generator) < 0.5
        if not pick.any():
            continue
        img[pick] = img[pick].flip(dim)
        sign = torch.tensor([-1.0 if c in FLIP_NEGATES[kind] else 1.0 for c in components], dtype=du.dtype)
        du[pick] = du[pick] * sign
        if dots is not None:
            dots[pick] = dots[pick] * torch.as_tensor(parity[kind], dtype=dots.dtype)
    return img, du, dots


class TactileDataset(Dataset):
    """One split as ``(image (C,h,w), q* (), Δu* (K,))`` samples; images are preprocessed once, up front.

    With ``plates`` (``{plate_id: Plate}``, :meth:`expert.dataset.BrailleDataset.plates`) each sample has a
    second channel, its location's expected dot grid (:func:`learn.grid.expected_grid` over the sensing
    region ``window_mm``; C = 2). With ``dots`` (and/or ``pose``) as well, :attr:`dots` holds each frame's
    dot (pose) responses (:func:`learn.dots.dot_responses` of its full image at its location, moved by the
    registration of its two channels; ``None`` without), which :meth:`dots_of` hands to the model beside
    the images, and :attr:`parity` their signs under the training's flips. With ``pose_error`` (the
    frames' true contact offsets, (N, 6): :meth:`expert.dataset.BrailleDataset.true_pose_error`),
    :attr:`pose_error` holds its components for training-only supervision (``train.aux_pose``).
    """

    def __init__(self, arrays: SplitArrays, components: list[str], input_size: tuple[int, int],
                 plates: dict | None = None, window_mm: tuple[float, float] = DEFAULT_REGION_MM,
                 dots: bool = False, pose: bool = False, pose_error: np.ndarray | None = None):
        unknown = [c for c in components if c not in POSE_NAMES]
        if unknown:
            raise ValueError(f"train.components: unknown {unknown}; allowed {POSE_NAMES}")
        cols = [POSE_NAMES.index(c) for c in components]
        self.images = torch.from_numpy(np.stack([preprocess(im, input_size) for im in arrays.images])
                                       if len(arrays.images) else np.zeros((0, 1, input_size[1], input_size[0]),
                                                                           np.float32))
        if plates is not None:
            self.images = torch.cat([self.images, torch.from_numpy(location_grids(arrays, plates, input_size,
                                                                                        window_mm))], 1)
        self.dots = None
        self.parity = {kind: responses_parity(dots, pose, kind) for kind in ("hflip", "vflip")}
        if dots or pose:
            if plates is None:
                raise ValueError("the dot responses are measured at the expected grid: they need the plates")
            self.dots = torch.from_numpy(frame_dot_responses(arrays, plates, self.images, input_size, window_mm,
                                                             dots, pose))
        self.quality = torch.from_numpy(arrays.quality.astype(np.float32))
        self.action = torch.from_numpy(arrays.action[:, cols].astype(np.float32))
        self.defects = torch.from_numpy((np.asarray(arrays.defects) > 0).astype(np.float32))  # (N, 5) present?
        self.groups = arrays.episode_index.copy()
        # privileged, training only: the true contact offsets (N, K) of the components (BrailleDataset.true_pose_error)
        self.pose_error = (None if pose_error is None
                           else torch.from_numpy(np.asarray(pose_error)[:, cols].astype(np.float32)))

    def __len__(self) -> int:
        return len(self.quality)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        return self.images[i], self.quality[i], self.action[i]

    def dots_of(self, i) -> torch.Tensor | None:
        """The dot responses of frames ``i`` (``None`` for a dataset built without them)."""
        return None if self.dots is None else self.dots[i]

    @classmethod
    def from_path(cls, path: str, split: str, components: list[str], input_size: tuple[int, int],
                  grid: bool = False, dots: bool = False, pose: bool = False) -> TactileDataset:
        """Load a split of an exported dataset (``grid``: the expected grid channel; ``dots``, ``pose``: responses)."""
        ds = BrailleDataset(path)
        return cls(ds.split(split), components, input_size, ds.plates() if grid or dots or pose else None,
                   ds.window_mm(), dots, pose)


def location_grids(arrays: SplitArrays, plates: dict, input_size: tuple[int, int],
                   window_mm: tuple[float, float] = DEFAULT_REGION_MM) -> np.ndarray:
    """``(N, 1, h, w)``: each frame's expected grid at its location (one drawing per plate, line and window)."""
    w, h = input_size
    out = np.zeros((len(arrays.quality), 1, h, w), np.float32)
    if not len(out):
        return out
    if arrays.line is None or arrays.x_mm is None:
        raise ValueError("the expected grid needs each frame's line and window (SplitArrays.line, .x_mm)")
    missing = sorted(set(arrays.plate_id.tolist()) - set(plates))
    if missing:
        raise ValueError(f"the expected grid: no plate {missing} among the dataset's plates {sorted(plates)}")
    drawn: dict[tuple, np.ndarray] = {}
    for i, key in enumerate(zip(arrays.plate_id.tolist(), arrays.line.tolist(), arrays.x_mm.tolist(), strict=True)):
        if key not in drawn:
            drawn[key] = expected_grid(plates[key[0]], int(key[1]), float(key[2]), input_size, window_mm)
        out[i, 0] = drawn[key]
    return out


def frame_dot_responses(arrays: SplitArrays, plates: dict, images: torch.Tensor, input_size: tuple[int, int],
                        window_mm: tuple[float, float] = DEFAULT_REGION_MM, quality: bool = True,
                        pose: bool = False) -> np.ndarray:
    """``(N, responses)``: each frame's dot and/or pose responses, its full image measured where its grid registers.

    ``images``: the frames' network inputs (N, 2, h, w), image and expected grid, whose registration
    (:func:`learn.model.register_grid`) gives each frame's shift.
    """
    out = np.zeros((len(arrays.quality), responses_size(quality, pose)), np.float32)
    if not len(out):
        return out
    shift = register_grid(images).numpy()
    for i, (pid, line, x_mm) in enumerate(zip(arrays.plate_id.tolist(), arrays.line.tolist(), arrays.x_mm.tolist(),
                                              strict=True)):
        out[i] = dot_responses(arrays.images[i], plates[pid], int(line), float(x_mm), shift[i], input_size, window_mm,
                               quality, pose)
    return out


class GroupBalancedSampler(Sampler[list[int]]):
    """Mini-batches drawn by demonstration group with ≈ 1:1 accepted:rejected.

    Each batch takes ``batch_size // 2`` groups at random (without replacement within an epoch as
    far as they last) and, from each, its accepted frame and one of its rejected frames when it has
    any; groups without rejections contribute their accepted frame only, and the batch is topped up
    with rejected frames from other groups so that it stays balanced. An epoch has
    ``ceil(n_groups / (batch_size // 2))`` batches.
    """

    def __init__(self, quality: np.ndarray, groups: np.ndarray, batch_size: int, seed: int = 0):
        if batch_size < 2:
            raise ValueError(f"train.batch_size={batch_size}: must be >= 2 for balanced batches")
        self.batch_size, self.seed, self.epoch = batch_size, seed, 0
        self.accepted: dict[int, int] = {}
        self.rejected: dict[int, list[int]] = {}
        for i, (q, g) in enumerate(zip(quality, groups, strict=True)):
            if q >= 0.5:
                self.accepted[int(g)] = i
            else:
                self.rejected.setdefault(int(g), []).append(i)
        self.group_ids = sorted(self.accepted)
        self.all_rejected = [i for v in self.rejected.values() for i in v]

    def __len__(self) -> int:
        return math.ceil(len(self.group_ids) / max(1, self.batch_size // 2))

    def set_epoch(self, epoch: int) -> None:
        """Reseed for another epoch (deterministic per epoch)."""
        self.epoch = epoch

    def __iter__(self) -> Iterator[list[int]]:
        rng = np.random.default_rng([self.seed, self.epoch])
        order = rng.permutation(self.group_ids)
        per = max(1, self.batch_size // 2)
        for b in range(len(self)):
            chosen = order[b * per : (b + 1) * per]
            acc = [self.accepted[int(g)] for g in chosen]
            rej = [int(rng.choice(self.rejected[int(g)])) for g in chosen if int(g) in self.rejected]
            while len(rej) < len(acc) and self.all_rejected:
                rej.append(int(rng.choice(self.all_rejected)))
            yield acc + rej
