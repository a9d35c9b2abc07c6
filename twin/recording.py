"""rerun recordings of the twin (rerun-sdk 0.41): plate, robot, sensor pose, frames and defects.

Entity layout (one blueprint, :func:`blueprint`), all lengths in mm in a right-handed, z-up world
that *is* the robot base frame B:

* ``world/plate`` (static per placement): the slab as a box and each dot as a flattened ellipsoid
  (a stand-in for the cap), placed with the actual ``T_BP``;
* ``world/robot``: a stick figure through the joint origins, and ``world/robot/sensor`` the housing
  as a box at the simulated sensor pose, on the ``press`` timeline;
* ``robot/joints``: the 7 measured joint angles (rad) as scalars;
* ``tactile/image`` (the paper's 8-bit image) with ``tactile/image/dots`` — one marker per
  ground-truth dot, coloured by the inspector's verdict —, ``tactile/depth`` (mm), and
  ``tactile/raw`` (RGB, when rendered);
* ``tactile/force_n`` scalar and ``log`` text lines with each press's defects.

Give each parallel job its own ``recording_id`` (the CLIs derive it from their job).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pybullet as pb
import rerun as rr
import rerun.blueprint as rrb

from common.png import encode as png  # the recordings' tactile images (lossless, fast)
from plates.layout import Plate
from twin.inspector import Inspection

STATUS_COLOURS = {
    "ok": (60, 200, 80), "not_judged": (150, 150, 150), "missing": (230, 40, 40), "incomplete": (250, 150, 30),
    "merged": (200, 60, 220), "deformed": (40, 120, 250), "spurious": (250, 250, 40),
}


def blueprint() -> rrb.Blueprint:
    """The twin's default layout: 3-D cell, tactile image with verdicts, depth, time series, log."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(origin="world", name="cell (B, mm)"),
            rrb.Vertical(
                rrb.Spatial2DView(origin="tactile/image", name="tactile image + verdicts"),
                rrb.Spatial2DView(origin="tactile/depth", name="gel depth (mm)"),
            ),
            rrb.Vertical(
                rrb.TimeSeriesView(origin="tactile/force_n", name="force (N)"),
                rrb.TimeSeriesView(origin="robot/joints", name="joints (rad)"),
                rrb.TextLogView(origin="log", name="defects"),
            ),
            column_shares=[2, 2, 1],
        ),
        collapse_panels=True,
    )


def partial_path(path: Path) -> Path:
    """Where a recording is written until it is complete: ``press.rrd`` → ``press.partial.rrd``."""
    return path.with_name(path.stem + ".partial" + path.suffix)


class TwinRecorder:
    """Writes one ``.rrd`` file (headless).

    The stream goes to ``<name>.partial.rrd`` and is renamed to ``path`` by :meth:`close`, when rerun
    has written the file's end: a run killed on the way leaves a file that says it is partial.
    """

    def __init__(self, path: str | Path, recording_id: str, application_id: str = "braille-twin"):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rec = rr.RecordingStream(application_id, recording_id=recording_id)
        self.rec.save(partial_path(self.path), default_blueprint=blueprint())
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self.index = 0

    def log_plate(self, plate: Plate, T_BP: np.ndarray, name: str = "plate") -> None:
        """The plate at its actual pose (static until the next placement)."""
        g = plate.geometry
        x0, y0, x1, y1 = plate.bounds_mm
        t = g.base_thickness_mm
        # Transform3D takes the P→B rotation matrix directly (columns = P's axes in B), no quaternion needed
        self.rec.log(f"world/{name}", rr.Transform3D(translation=T_BP[:3, 3], mat3x3=T_BP[:3, :3]), static=True)
        self.rec.log(f"world/{name}/slab", rr.Boxes3D(centers=[[(x0 + x1) / 2, (y0 + y1) / 2, t / 2]],
                                                     half_sizes=[[(x1 - x0) / 2, (y1 - y0) / 2, t / 2]],
                                                     colors=[(30, 30, 34)]), static=True)
        c = plate.dot_centres()
        # dots rise towards −z_P; an ellipsoid centred on the base face with half-height h shows the cap
        self.rec.log(f"world/{name}/dots", rr.Ellipsoids3D(
            centers=np.column_stack([c, np.zeros(len(c))]),
            half_sizes=np.tile([g.dot_radius_mm, g.dot_radius_mm, g.dot_height_mm], (len(c), 1)),
            colors=[(235, 235, 235)], fill_mode="solid"), static=True)

    def log_robot(self, robot: int, client: int) -> None:
        """Stick figure of the arm and the sensor housing at the current simulated state."""
        pts = [np.zeros(3)]
        for link in range(10):
            s = pb.getLinkState(robot, link, computeForwardKinematics=True, physicsClientId=client)
            pts.append(np.asarray(s[4]) * 1000.0)  # PyBullet metres → mm
        self.rec.log("world/robot/arm", rr.LineStrips3D([np.array(pts[:8])], radii=[18.0], colors=[(220, 220, 225)]))
        s = pb.getLinkState(robot, 8, computeForwardKinematics=True, physicsClientId=client)
        R = np.array(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)  # sensor_body frame → B
        self.rec.log("world/robot/sensor", rr.Transform3D(translation=np.asarray(s[4]) * 1000.0, mat3x3=R))
        self.rec.log("world/robot/sensor/housing", rr.Boxes3D(centers=[[0, 0, 10.25]], half_sizes=[[26.4, 13.5, 10.25]],
                                                              colors=[(90, 90, 96)]), static=True)

    def log_press(self, result, inspection: Inspection | None, label: str = "",
                  robot: int | None = None, client: int | None = None, depth: bool = True) -> None:
        """One press on the ``press`` timeline (``result`` is a :class:`twin.world.PressResult`)."""
        rec = self.rec
        rec.set_time("press", sequence=self.index)
        self.index += 1
        if robot is not None and client is not None:
            self.log_robot(robot, client)
        rec.log("robot/joints", rr.Scalars(result.q_measured))
        f = result.frame
        # the image goes in as PNG (lossless, ~20× smaller than raw pixels); depth maps are optional (4 B/px)
        rec.log("tactile/image", rr.EncodedImage(contents=png(f.image), media_type="image/png"))
        if depth:
            rec.log("tactile/depth", rr.DepthImage(f.depth_mm, meter=1000.0))  # depth in mm: 1000 units per metre
        if f.raw_rgb is not None:
            rec.log("tactile/raw", rr.Image(f.raw_rgb))
        rec.log("tactile/force_n", rr.Scalars(f.force_n))
        if inspection is not None:
            d = inspection.dots
            if d:
                rec.log("tactile/image/dots", rr.Points2D(
                    [[x.u, x.v] for x in d], radii=[6.0], colors=[STATUS_COLOURS[x.status] for x in d],
                    labels=[x.status for x in d]))
            level = rr.TextLogLevel.INFO if inspection.acceptable else rr.TextLogLevel.WARN
            rec.log("log", rr.TextLog(f"{label} {inspection.summary} F={f.force_n:.2f} N".strip(), level=level))

    def close(self) -> None:
        """Flush and finish the file, then give it its name."""
        self.rec.flush()
        self.rec.disconnect()
        os.replace(partial_path(self.path), self.path)
