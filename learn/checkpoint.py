"""Checkpoints: weights plus everything needed to use or resume them, loaded with ``weights_only=True``.

Content (plain types and tensors only, so the safe unpickler accepts it): ``format``, ``model``
(state dict), ``optimizer`` (state dict), ``epoch``, ``best_val_loss``, ``config`` (the resolved
train config as a dict), ``s`` (the normaliser, list), ``components``, ``input_size``,
``rng`` (torch CPU RNG state, numpy sampler seed), ``versions``, ``expected_grid`` (the model takes the
location's expected grid as a second channel; absent in older checkpoints: false), ``grid_branch``
(how its correction head sees the grid, :data:`learn.config.GRID_BRANCHES`; absent in the expected grid's
first checkpoints: ``stem``), ``quality_dots`` (its quality head also sees the dot responses,
:mod:`learn.dots`; absent: false), ``pose_dots`` (its correction head also sees the pose responses;
absent: false), ``window_mm``.
"""

from __future__ import annotations

from pathlib import Path

import torch

from common.io import atomic_write

FORMAT = "braille-twin/policy@1"


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt or does not fit the run."""


def save(path: Path, payload: dict) -> None:
    """Write atomically (temporary file, fsync, rename); equal payloads give equal bytes.

    ``torch.save`` given a path names the zip archive's folder after the file, here the temporary
    file's random name, so two saves of one payload (a copy, a kept best epoch) differed, and with
    them any sha256 of the file; given an open file it names it ``archive``.
    """
    def write(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            torch.save({"format": FORMAT, **payload}, f)

    atomic_write(Path(path), write)


def load(path: str | Path) -> dict:
    """Read a checkpoint safely.

    Raises:
        CheckpointError: missing file, not a checkpoint (corrupt or foreign), or another format.
    """
    p = Path(path)
    if not p.is_file():
        raise CheckpointError(f"checkpoint {p}: no such file (train one with braille-train)")
    try:
        data = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for truncated/foreign files
        raise CheckpointError(f"checkpoint {p}: unreadable ({type(exc).__name__}: {str(exc)[:200]})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"checkpoint {p}: not a {FORMAT} checkpoint")
    return data


def check_compatible(data: dict, components: list[str], input_size: list[int], path: str | Path,
                     expected_grid: bool = False, grid_branch: str = "registration",
                     quality_dots: bool = False, pose_dots: bool = False) -> None:
    """Raise :class:`CheckpointError` if the checkpoint was trained for other components, input size or inputs."""
    if list(data["components"]) != list(components) or list(data["input_size"]) != list(input_size):
        raise CheckpointError(
            f"checkpoint {path}: trained for components {data['components']} at input {data['input_size']}, "
            f"but this run uses {list(components)} at {list(input_size)}")
    inputs = [("expected_grid", bool(data.get("expected_grid", False)), bool(expected_grid), "the model's inputs")]
    if expected_grid:
        inputs.append(("grid_branch", branch_of(data), grid_branch, "the correction head's inputs"))
    inputs.append(("quality_dots", bool(data.get("quality_dots", False)), bool(quality_dots),
                   "the quality head's inputs"))
    inputs.append(("pose_dots", bool(data.get("pose_dots", False)), bool(pose_dots), "the correction head's inputs"))
    for field, trained, now, what in inputs:
        if trained != now:
            raise CheckpointError(f"checkpoint {path}: trained with train.{field}={trained!r}, but this run uses "
                                  f"train.{field}={now!r} ({what} differ)")


def branch_of(data: dict) -> str | None:
    """How a checkpoint's correction head sees the expected grid (``None``: it does not; absent: ``stem``)."""
    if not data.get("expected_grid", False):
        return None
    return data.get("grid_branch") or "stem"  # the expected grid's first checkpoints had the stem only
