"""``braille-read``'s structured config (the schema of ``conf/read.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from common.app import register_schema
from learn.closed_loop.loop import ReadConfig
from learn.closed_loop.strategies import strategy_names
from plates.corpus import corpus
from reconstruct.cells import CellConfig
from reconstruct.decode import DecodeConfig, LLMConfig
from reconstruct.fusion import FusionConfig
from reconstruct.refine import RefineConfig
from twin.config import TwinRunConfig

ONLINE = ["en06", "en07", "en08", "en09", "en10", "zh06", "zh07", "zh08", "zh09", "zh10"]


@dataclass
class ReadAppConfig(TwinRunConfig):
    """``braille-read``: closed-loop reading of the online plates with one or more strategies."""

    policy: str = "outputs/train/policy.pt"
    plate_dir: str | None = None  # a braille-plates output folder holding the plates; null: the built-in corpus
    strategies: list[str] = field(default_factory=strategy_names)  # names registered in strategies.py
    plates: list[str] = field(default_factory=lambda: list(ONLINE))
    lines: list[int] = field(default_factory=lambda: [0, 1, 2, 3])
    figures: bool = True
    jobs: int = 2  # worker processes the plates are shared out over (the result does not depend on it)
    read: ReadConfig = field(default_factory=ReadConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    refine: RefineConfig = field(default_factory=RefineConfig)
    cells: CellConfig = field(default_factory=CellConfig)
    decode: DecodeConfig = field(default_factory=DecodeConfig)
    llm: LLMConfig = field(default_factory=LLMConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        bad = [s for s in self.strategies if s not in strategy_names()]
        if bad or not self.strategies:
            raise ValueError(f"strategies={list(self.strategies)}: allowed {strategy_names()}")
        if not self.plates:
            raise ValueError("plates=[]: name at least one plate")
        if not 1 <= self.jobs <= 64:
            raise ValueError(f"jobs={self.jobs}: need 1..64 worker processes")
        if not self.lines or len(set(self.lines)) != len(self.lines):
            raise ValueError(f"lines={list(self.lines)}: need at least one line, each once")
        if self.decode.method == "llm" and not self.llm.base_url:
            raise ValueError("decode.method=llm: set llm.base_url to an OpenAI-compatible endpoint")
        unknown = [p for p in self.plates if p not in corpus()] if self.plate_dir is None else []
        if unknown:
            raise ValueError(f"plates={list(self.plates)}: unknown {unknown}; corpus plates are {list(corpus())} "
                             "(a plate of your own: plate_dir=<braille-plates out_dir> plates=[<its id>])")


register_schema("read_schema", ReadAppConfig)  # the first entry of conf/read.yaml's defaults
