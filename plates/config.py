"""Structured configs of the plates stage, registered in Hydra's ConfigStore.

They are the schema of ``conf/plates.yaml``: Hydra type-checks overrides against them, and
``OmegaConf.to_object`` builds these dataclasses, whose ``__post_init__`` validates values and
cross-field constraints with errors that name the field, the value and what is allowed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from common.app import RunConfig, register_schema
from plates.geometry import DEFAULT_PRESET, PRESETS, BrailleGeometry, resolve_geometry
from plates.layout import Margins, PlateLimits
from plates.translate import DEFAULT_TABLE, LANGUAGES, TABLES
from plates.window import SensingWindow


@dataclass
class GeometryOverrides:
    """Values (mm) replacing the preset's; ``null`` keeps the preset value."""

    dot_base_diameter_mm: float | None = None
    dot_height_mm: float | None = None
    dot_pitch_mm: float | None = None
    cell_pitch_mm: float | None = None
    line_pitch_mm: float | None = None
    base_thickness_mm: float | None = None


@dataclass
class MarginsConfig:
    """Plate border around the text block (mm)."""

    left_mm: float = 15.0
    right_mm: float = 15.0
    top_mm: float = 10.0
    bottom_mm: float = 10.0

    def __post_init__(self) -> None:
        Margins(self.left_mm, self.right_mm, self.top_mm, self.bottom_mm)  # validates


@dataclass
class PlateConfig:
    """One user plate (``lines`` or ``text_file``); when both are null the corpus is used.

    ``table`` and ``preset`` default per language: en → ``en-ueb-g2`` / ``nls800``,
    zh → ``zhcn-cbs`` / ``gbt15720``.
    """

    plate_id: str | None = None
    language: str = "en"
    table: str | None = None
    preset: str | None = None
    geometry: GeometryOverrides = field(default_factory=GeometryOverrides)
    margins: MarginsConfig = field(default_factory=MarginsConfig)
    size_mm: list[float] | None = None
    max_cells_per_line: int | None = None
    wrap: bool = False
    limits: PlateLimits = field(default_factory=PlateLimits)  # the largest plate laid out (checked before meshing)
    lines: list[str] | None = None
    text_file: str | None = None

    def __post_init__(self) -> None:
        if self.language not in LANGUAGES:
            raise ValueError(f"plate.language={self.language!r}: allowed: {list(LANGUAGES)}")
        if self.table is not None:
            if self.table not in TABLES:
                raise ValueError(f"plate.table={self.table!r}: allowed: {sorted(TABLES)}")
            if TABLES[self.table][0] != self.language:
                raise ValueError(
                    f"plate.table={self.table!r} is a {TABLES[self.table][0]!r} table; plate.language={self.language!r}"
                    f" allows {sorted(t for t, (lang, _) in TABLES.items() if lang == self.language)}"
                )
        if self.preset is not None and self.preset not in PRESETS:
            raise ValueError(f"plate.preset={self.preset!r}: allowed: {sorted(PRESETS)}")
        if self.size_mm is not None and (
            len(self.size_mm) != 2 or not all(math.isfinite(v) and v > 0 for v in self.size_mm)
        ):
            raise ValueError(f"plate.size_mm={list(self.size_mm)}: expected [width_mm, height_mm], both > 0, or null")
        if self.max_cells_per_line is not None and self.max_cells_per_line < 1:
            raise ValueError(f"plate.max_cells_per_line={self.max_cells_per_line}: must be >= 1 or null")
        if self.wrap and self.max_cells_per_line is None:
            raise ValueError("plate.wrap=true needs plate.max_cells_per_line (the wrap width in cells)")
        if self.lines is not None and self.text_file is not None:
            raise ValueError("plate.lines and plate.text_file are both set; give one of them")
        self.geometry_resolved()  # validates the dimensions now, not when the first plate is built

    @property
    def resolved_table(self) -> str:
        """The table in use."""
        return self.table or DEFAULT_TABLE[self.language]

    @property
    def resolved_preset(self) -> str:
        """The geometry preset in use."""
        return self.preset or DEFAULT_PRESET[self.language]

    def geometry_resolved(self, language: str | None = None) -> BrailleGeometry:
        """Preset ⊕ overrides, validated; ``language`` picks the default preset if none is set."""
        preset = self.preset or DEFAULT_PRESET[language or self.language]
        return resolve_geometry(preset, **vars(self.geometry))


@dataclass
class CorpusConfig:
    """Which built-in corpus plates to build (``null`` = all)."""

    ids: list[str] | None = None
    language: str | None = None


@dataclass
class MeshConfig:
    """Tessellation and outputs of the mesh stage."""

    tolerance_mm: float = 0.004
    segments: int | None = None
    rings: int | None = None
    counter_plate: bool = False
    counter_clearance_mm: float = 0.2

    def __post_init__(self) -> None:
        if not 0 < self.tolerance_mm <= 0.1:
            raise ValueError(f"mesh.tolerance_mm={self.tolerance_mm}: allowed 0 < value <= 0.1 (mm)")
        if self.segments is not None and not 8 <= self.segments <= 512:
            raise ValueError(f"mesh.segments={self.segments}: allowed 8..512 or null (from tolerance)")
        if self.rings is not None and not 2 <= self.rings <= 128:
            raise ValueError(f"mesh.rings={self.rings}: allowed 2..128 or null (from tolerance)")
        if not 0 <= self.counter_clearance_mm <= 1.0:
            raise ValueError(f"mesh.counter_clearance_mm={self.counter_clearance_mm}: allowed 0..1 (mm)")


@dataclass
class HeightMapConfig:
    """Resolution of ``heightmap.npz`` (mm/px); the sensor's is 0.035."""

    resolution_mm: float = 0.035

    def __post_init__(self) -> None:
        if not 0.005 <= self.resolution_mm <= 1.0:
            raise ValueError(f"heightmap.resolution_mm={self.resolution_mm}: allowed 0.005..1.0 (mm/px)")


@dataclass
class PlatesAppConfig(RunConfig):
    """``braille-plates``: build plates and write their files under ``out_dir`` (``seed`` is unused: no randomness)."""

    plate: PlateConfig = field(default_factory=PlateConfig)
    corpus: CorpusConfig = field(default_factory=CorpusConfig)
    mesh: MeshConfig = field(default_factory=MeshConfig)
    heightmap: HeightMapConfig = field(default_factory=HeightMapConfig)
    window: SensingWindow = field(default_factory=SensingWindow)  # counts each line's locations (plates.json)
    preview: bool = True
    jobs: int = 2  # worker processes the plates are built in (the files do not depend on it)

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1 <= self.jobs <= 64:
            raise ValueError(f"jobs={self.jobs}: allowed 1..64 worker processes")


register_schema("plates_schema", PlatesAppConfig)  # the first entry of conf/plates.yaml's defaults
