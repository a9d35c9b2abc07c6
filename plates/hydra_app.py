"""Small helpers shared by the Hydra apps: typed configs and the output directory.

Library code, not a CLI: every ``*/cli.py`` imports it, nothing imports a CLI.
"""

from __future__ import annotations

import logging
import os
import subprocess
from pathlib import Path
from typing import TypeVar

from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

T = TypeVar("T")
log = logging.getLogger(__name__)


def to_object(cfg: DictConfig, kind: type[T]) -> T:
    """Build the structured config (running every ``__post_init__`` check).

    Raises:
        ValueError: with the validator's message (OmegaConf wraps it; we unwrap it).
    """
    try:
        obj = OmegaConf.to_object(cfg)
    except OmegaConfBaseException as exc:
        cause = exc.__cause__ or exc
        raise ValueError(str(cause).split("\n")[0] if exc.__cause__ else str(exc)) from None
    if not isinstance(obj, kind):
        raise TypeError(f"config is a {type(obj).__name__}, expected {kind.__name__}")
    return obj


def output_dir(out_dir: str | None) -> Path:
    """``out_dir`` if given (relative to the launch directory), else Hydra's run/sweep directory."""
    if out_dir:
        path = Path(out_dir)
        if not path.is_absolute():
            path = Path(os.getcwd()) / path
    else:
        path = Path(HydraConfig.get().runtime.output_dir)
    path.mkdir(parents=True, exist_ok=True)
    return path


def git_commit(short: bool = False) -> str:
    """The checkout's commit (for provenance and reports), or ``"unknown"`` outside a git checkout."""
    cmd = ["git", "rev-parse", *(["--short"] if short else []), "HEAD"]
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, timeout=10, cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"
