"""Structured configs of policy training (schema of ``conf/train.yaml``; profiles in ``conf/train/``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from common.app import RunConfig, register_schema
from expert.dataset import POSE_NAMES

GRID_BRANCHES = ("registration", "stem")  # how the correction head sees the expected grid (learn.model)


@dataclass
class TrainConfig:
    """Model, loss and schedule (``train=cpu`` default, ``train=paper`` for a GPU)."""

    profile: str = "cpu"
    input_size: list[int] = field(default_factory=lambda: [224, 128])  # width, height (px)
    components: list[str] = field(default_factory=lambda: ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"])
    epochs: int = 6
    batch_size: int = 16
    lr: float = 1e-4
    weight_decay: float = 1e-4
    beta: float = 1.0
    lambda_q: float = 1.0
    lambda_u: float = 1.0
    tau_q: float = 0.8
    pretrained: str | None = "imagenet"  # "imagenet" (torch hub cache, if present), a file path, or null
    device: str = "auto"
    threads: int = 0  # torch intra-op threads on the CPU (0: all cores)
    max_batches_per_epoch: int | None = None
    flip_augment: bool = False  # mirror training images along x / y with their corrections (learn.data.flip_batch)
    schedule: str = "constant"  # learning rate: constant (the paper) or cosine (to 0 over the epochs)
    # the cosine's length in epochs (null: epochs): longer than epochs stops training part of the way
    # down, at lr·½(1 + cos(π·epochs/schedule_epochs)); a run's epochs follow the same rates either way
    schedule_epochs: int | None = None
    # privileged supervision, training only: weight of a BCE head on which of the five defects the twin's
    # inspector found in the image (0: off, the paper's two heads only); the deployed policy has no such head
    aux_defects: float = 0.0
    # privileged supervision, training only: weight of a head regressing each training frame's true contact
    # offset to its location's ideal contact (the twin's sim.T_PS, accepted frames too; Δu* is the expert's
    # noisy, quantised answer to it), on the correction head's inputs; 0: off. The deployed policy has no such head
    aux_pose: float = 0.0
    channels_last: bool = False  # train in channels-last layout (CPU: 1.25–1.8× images/s, benchmarks/learn.py)
    # the location's expected dot grid as a second input, seen by the correction head only (learn.grid,
    # learn.model): the x part of Δu* is not in one image (docs/results.md); false: the paper's model
    expected_grid: bool = False
    # how the correction head sees it: "registration" (the grid's shift against the image, by normalised
    # cross-correlation: learn.model.register_grid) or "stem" (a small CNN of its own on the pair)
    grid_branch: str = "registration"
    # the quality head also sees what the image shows at the registered expected grid (learn.dots: blob
    # areas and fills at every dot position, parameter-free); needs expected_grid; false: the paper's head
    quality_dots: bool = False
    # the correction head also sees the pose responses at the registered expected grid (learn.dots: the
    # contact dots' bright share and grey level as planes over the window); needs expected_grid
    pose_dots: bool = False
    # their parts of the heads learn at this multiple of lr (fixed measurements of unit scale need
    # larger weights than the trunk's rate reaches in a short schedule; learn.model)
    dots_lr_scale: float = 50.0
    # after training, the kept weights' batch-norm statistics recomputed over the training images (one pass,
    # mirrored as in training, a cumulative average: torch.optim.swa_utils.update_bn) instead of the running
    # averages of the last ≈ 10 batches; false: the running ones (the paper)
    precise_bn: bool = False

    def __post_init__(self) -> None:
        if len(self.input_size) != 2 or not all(16 <= v <= 2048 for v in self.input_size):
            raise ValueError(f"train.input_size={list(self.input_size)}: expected [width, height], each 16..2048 px")
        bad = [c for c in self.components if c not in POSE_NAMES]
        if bad or not self.components or len(set(self.components)) != len(self.components):
            raise ValueError(f"train.components={list(self.components)}: distinct names from {POSE_NAMES}")
        if not 1 <= self.epochs <= 1000:
            raise ValueError(f"train.epochs={self.epochs}: allowed 1..1000")
        if not 2 <= self.batch_size <= 4096:
            raise ValueError(f"train.batch_size={self.batch_size}: allowed 2..4096")
        if not 0 <= self.aux_defects < 100:
            raise ValueError(f"train.aux_defects={self.aux_defects}: allowed 0 <= value < 100")
        if not 0 <= self.aux_pose < 100:
            raise ValueError(f"train.aux_pose={self.aux_pose}: allowed 0 <= value < 100")
        for name in ("lr", "weight_decay", "beta"):
            if not 0 < getattr(self, name) < 10:
                raise ValueError(f"train.{name}={getattr(self, name)}: allowed 0 < value < 10")
        if self.grid_branch not in GRID_BRANCHES:
            raise ValueError(f"train.grid_branch={self.grid_branch!r}: allowed {', '.join(GRID_BRANCHES)}")
        if self.quality_dots and not self.expected_grid:
            raise ValueError("train.quality_dots=true needs train.expected_grid=true (the responses are measured "
                             "at the location's expected grid)")
        if self.pose_dots and not self.expected_grid:
            raise ValueError("train.pose_dots=true needs train.expected_grid=true (the responses are measured "
                             "at the location's expected grid)")
        if not 0 < self.dots_lr_scale <= 1000:
            raise ValueError(f"train.dots_lr_scale={self.dots_lr_scale}: allowed 0 < value <= 1000")
        if self.schedule not in ("constant", "cosine"):
            raise ValueError(f"train.schedule={self.schedule!r}: allowed constant, cosine")
        if self.schedule_epochs is not None and not self.epochs <= self.schedule_epochs <= 1000:
            raise ValueError(f"train.schedule_epochs={self.schedule_epochs}: allowed null or "
                             f"train.epochs ({self.epochs}) .. 1000")
        if not 0 < self.tau_q < 1:
            raise ValueError(f"train.tau_q={self.tau_q}: allowed 0 < value < 1")
        if self.device not in ("auto", "cpu", "cuda") and not self.device.startswith("cuda:"):
            raise ValueError(f"train.device={self.device!r}: allowed auto, cpu, cuda, cuda:N")


@dataclass
class TrainAppConfig(RunConfig):
    """``braille-train``: train on an exported dataset, evaluate on its test split (Table I)."""

    dataset: str = "outputs/collect/dataset"
    experiment: str = "default"
    resume: str | None = None  # a last.pt / policy.pt of this dataset and training config to continue from
    finetune: bool = False  # with resume=: start a new run from its weights only (another dataset or config)
    record: bool = True  # train.rrd (scalars)
    train: TrainConfig = field(default_factory=TrainConfig)


register_schema("train_schema", TrainAppConfig)  # the first entry of conf/train.yaml's defaults
