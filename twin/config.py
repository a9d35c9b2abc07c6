"""Structured configs of the twin, registered in Hydra's ConfigStore (schema of ``conf/press.yaml``)."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import ClassVar

from common.app import RunConfig, register_schema, resolve_path
from plates.window import SensingWindow
from twin.contact import ContactConfig
from twin.inspector import InspectorConfig
from twin.perturbation import PerturbationConfig
from twin.sensor import SensorConfig
from twin.world import WorldConfig


@dataclass
class TwinConfig:
    """Everything that defines the simulated cell (built by :func:`twin.factory.make_twin`)."""

    window: SensingWindow = field(default_factory=SensingWindow)  # imaged region and trajectory step (mm)
    world: WorldConfig = field(default_factory=WorldConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    contact: ContactConfig = field(default_factory=ContactConfig)
    inspector: InspectorConfig = field(default_factory=InspectorConfig)


@dataclass
class TwinRunConfig(RunConfig):
    """The preamble of every app that runs the twin: :class:`RunConfig`, recording, the cell, the errors."""

    record: bool = True  # write rerun recordings (.rrd)
    twin: TwinConfig = field(default_factory=TwinConfig)
    perturbation: PerturbationConfig = field(default_factory=PerturbationConfig)


@dataclass
class SweepConfig:
    """One-at-a-time offsets from the ideal contact, one contact-sheet row each (mm, deg)."""

    depth_mm: list[float] = field(default_factory=lambda: [-0.3, -0.2, -0.1, 0.0, 0.1, 0.2, 0.3])
    roll_deg: list[float] = field(default_factory=lambda: [-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5])
    pitch_deg: list[float] = field(default_factory=lambda: [-1.5, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5])
    x_mm: list[float] = field(default_factory=lambda: [-3.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0])
    y_mm: list[float] = field(default_factory=lambda: [-2.0, -1.5, -1.0, 0.0, 1.0, 1.5, 2.0])

    LIMITS: ClassVar[dict[str, float]] = {"depth_mm": 3.0, "roll_deg": 20.0, "pitch_deg": 20.0, "x_mm": 30.0,
                                          "y_mm": 30.0}

    def __post_init__(self) -> None:
        for axis, lim in self.LIMITS.items():
            values = list(getattr(self, axis))
            bad = [v for v in values if not (isinstance(v, int | float) and math.isfinite(v) and abs(v) <= lim)]
            if bad:
                raise ValueError(f"sweep.{axis}={values}: {bad} not allowed; each value must be finite, within ±{lim}")


@dataclass
class PressAppConfig(TwinRunConfig):
    """``braille-press``: press one plate location over a perturbation grid."""

    plate_id: str = "en01"
    plate_dir: str | None = None  # a braille-plates output directory; null: build plate_id from the corpus
    line: int = 0
    location: int = 1
    rgb: bool = False
    sweep: SweepConfig = field(default_factory=SweepConfig)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.line < 0 or self.location < 0:
            raise ValueError(f"line={self.line}, location={self.location}: must be >= 0")


register_schema("press_schema", PressAppConfig)


@dataclass
class CalibrateAppConfig(RunConfig):
    """``braille-calibrate``: fit the gel to real presses (twin.calibration).

    ``data``: a force–indentation file (null: the shipped Xense G1 presses,
    ``twin/assets/xense_gel_force.json``); ``fit``: which of ``twin.calibration.FITTABLE`` to fit (the
    others stay at ``sensor``'s and the ``rig_*`` values). The rig (twin.calibration.Rig, never given
    to the sensor): ``rig_stiffness_n_per_mm`` its series stiffness (N/mm; null: rigid unless
    fitted), ``rig_tilt_deg`` / ``rig_tilt_azimuth_deg`` the indenter face's misalignment,
    ``first_contact_n`` the force at which it declares first contact (the shipped presses: 0.025 N)
    and ``rig_contact_offset_mm`` its travel past that before counting; ``rig_file``: take them from
    a calibration's ``gel_fit.json``/``calibration.json`` (``shipped``: the shipped one). ``fit=[]``
    fits nothing: it reports the given gel through that rig on ``data`` (checking a calibration on
    other presses). ``weights``: ``std`` (χ²), ``relative`` or ``auto``. ``name``: of the written
    ``sensor/<name>.yaml``.
    """

    out_dir: str | None = "outputs/calibrate"
    data: str | None = None
    indenters: list[str] | None = None
    fit: list[str] = field(default_factory=lambda: ["gel_modulus_mpa", "gel_stiffening", "rig_stiffness_n_per_mm",
                                                    "rig_tilt_deg", "rig_contact_offset_mm"])
    rig_stiffness_n_per_mm: float | None = None
    rig_tilt_deg: float = 0.0
    rig_tilt_azimuth_deg: float = 0.0
    rig_contact_offset_mm: float = 0.0
    first_contact_n: float = 0.025
    rig_file: str | None = None
    weights: str = "auto"
    name: str = "calibrated"
    plot: bool = True
    sensor: SensorConfig = field(default_factory=SensorConfig)
    window: SensingWindow = field(default_factory=SensingWindow)

    def __post_init__(self) -> None:
        super().__post_init__()
        from twin.calibration import FITTABLE, WEIGHTS

        bad = [p for p in self.fit if p not in FITTABLE]
        if bad:
            raise ValueError(f"fit={list(self.fit)}: allowed a subset of {list(FITTABLE)} ([]: evaluate only)")
        if self.weights not in WEIGHTS:
            raise ValueError(f"weights={self.weights!r}: allowed {list(WEIGHTS)}")
        self.rig()  # its range checks name the field
        if not re.fullmatch(r"[A-Za-z0-9_-]+", self.name):
            raise ValueError(f"name={self.name!r}: letters, digits, '_' and '-' only (it names a config file)")

    def rig(self):
        """The press rig (twin.calibration.Rig): ``rig_file``'s if given, else the ``rig_*`` fields."""
        from twin.calibration import Rig, load_rig

        if self.rig_file is not None:
            if self.rig_file == "shipped":
                return load_rig(Path(str(resources.files("twin").joinpath("assets/gel_fit.json"))))
            p = resolve_path(self.rig_file)
            if not p.is_file():
                raise FileNotFoundError(f"rig_file={self.rig_file!r}: no such file ({p}); give a gel_fit.json or "
                                        "calibration.json, or 'shipped'")
            return load_rig(p)
        return Rig(self.rig_stiffness_n_per_mm, self.rig_tilt_deg, self.rig_tilt_azimuth_deg,
                   self.rig_contact_offset_mm, self.first_contact_n)

    def resolved_data(self) -> Path:
        """The force file: ``data`` (relative to the launch directory) or the shipped presses."""
        if self.data is None:
            return Path(str(resources.files("twin").joinpath("assets/xense_gel_force.json")))
        p = resolve_path(self.data)
        if not p.is_file():
            raise FileNotFoundError(f"data={self.data!r}: no such file ({p})")
        return p


register_schema("calibrate_schema", CalibrateAppConfig)  # the first entry of conf/press.yaml's defaults
