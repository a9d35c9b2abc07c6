"""Structured configs of the expert and the dataset factory (schema of ``conf/collect.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from common.app import register_schema
from expert.design import DesignConfig
from expert.expert import ExpertConfig
from twin.config import TwinRunConfig


@dataclass
class CollectAppConfig(TwinRunConfig):
    """``braille-collect``: collect demonstration shards, merge them, or validate a dataset.

    ``shard=null`` collects every shard and merges them, the shards shared out over ``jobs`` worker
    processes (:func:`common.workers.in_workers`; one process does them all with ``jobs=1``);
    ``shard=i`` collects only shard i of ``n_shards`` (for ``-m shard=0,1,...`` multiruns; the last
    shard to finish merges). A group's
    data depend neither on the sharding nor on ``jobs``: the dataset is the same byte for byte.
    """

    out_dir: str = "outputs/collect"
    experiment: str = "default"
    shard: int | None = None
    n_shards: int = 4
    jobs: int = 2  # worker processes the shards are shared out over when shard=null (the data do not depend on it)
    merge: bool = False
    validate: str | None = None
    record_depth: bool = False
    design: DesignConfig = field(default_factory=DesignConfig)
    expert: ExpertConfig = field(default_factory=ExpertConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1 <= self.n_shards <= 4096:
            raise ValueError(f"n_shards={self.n_shards}: allowed 1..4096")
        if not 1 <= self.jobs <= 64:
            raise ValueError(f"jobs={self.jobs}: allowed 1..64 worker processes")
        if self.shard is not None and not 0 <= self.shard < self.n_shards:
            raise ValueError(f"shard={self.shard}: allowed 0..{self.n_shards - 1} (n_shards={self.n_shards}) or null")


register_schema("collect_schema", CollectAppConfig)  # the first entry of conf/collect.yaml's defaults
