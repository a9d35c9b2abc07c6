"""The press sweep behind ``braille-press``: one location pressed over one-at-a-time perturbations.

Rows of ``contact_sheet.png`` vary one of depth, roll, pitch, x, y around the ideal contact of the
location (the other four at their ideal values); each tile is the paper's 8-bit image with the
inspector's markers (green ok, red missing, orange incomplete, magenta merged, blue deformed,
yellow spurious) and its verdict. ``press.json`` lists every press; ``press.rrd`` records them.
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import numpy as np
from tqdm import tqdm

from common.io import atomic_write_json
from plates.builder import load_or_build_plate
from plates.corpus import corpus
from twin.config import PressAppConfig
from twin.contact import ideal_contact_pose, ideal_T_PS, perturbed_pose
from twin.factory import make_twin
from twin.inspector import Inspection
from twin.perturbation import placement_error_vector, plate_centre_mm, sample_placement_error
from twin.recording import STATUS_COLOURS, TwinRecorder
from twin.world import IKError, UnsafeContactError

log = logging.getLogger(__name__)
AXES = ("depth_mm", "roll_deg", "pitch_deg", "x_mm", "y_mm")


def tile(image: np.ndarray, inspection: Inspection | None, caption: str, scale: float = 0.5) -> np.ndarray:
    """A contact-sheet tile: the image (BGR), dot markers and a caption bar."""
    img = cv2.cvtColor(image, cv2.COLOR_GRAY2BGR)
    ok = inspection is not None and inspection.acceptable
    if inspection is not None:
        for d in inspection.dots:
            r, g, b = STATUS_COLOURS[d.status]
            cv2.circle(img, (round(d.u), round(d.v)), 7, (b, g, r), 2, lineType=cv2.LINE_AA)
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    bar = np.full((34, img.shape[1], 3), (40, 120, 40) if ok else (40, 40, 150), np.uint8)
    cv2.putText(bar, caption[:48], (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    verdict = "unsafe / unreachable" if inspection is None else inspection.summary
    cv2.putText(bar, verdict[:48], (4, 29), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (255, 255, 255), 1, cv2.LINE_AA)
    return np.vstack([bar, img])


def contact_sheet(rows: list[list[np.ndarray]]) -> np.ndarray:
    """Rows of equally sized tiles stacked into one image; short rows padded with black tiles."""
    width = max(len(r) for r in rows)
    blank = np.zeros_like(rows[0][0])
    return np.vstack([np.hstack(r + [blank] * (width - len(r))) for r in rows])


def press_sweep(cfg: PressAppConfig, out: Path) -> dict:
    """Do the sweep; write ``contact_sheet.png``, ``press.json`` and ``press.rrd`` into ``out``."""
    if cfg.plate_dir is None and cfg.plate_id not in corpus():
        raise ValueError(f"plate_id={cfg.plate_id!r}: not a corpus plate ({list(corpus())}); give plate_dir=...")
    plate, hm = load_or_build_plate(cfg.plate_id, cfg.plate_dir, cfg.twin.window)
    root = np.random.SeedSequence(cfg.seed)
    placement_rng, press_rng = (np.random.default_rng(s) for s in root.spawn(2))
    tc = cfg.twin
    ideal = ideal_T_PS(plate, cfg.line, cfg.location, tc.contact, tc.window)  # a bad line/location: before any file
    recorder = (TwinRecorder(out / "press.rrd", recording_id=f"press-{plate.plate_id}-{cfg.seed}") if cfg.record
                else None)
    rows, records = [], []
    with make_twin(tc, cfg.perturbation, noise_seed=cfg.seed, rng=press_rng) as world:
        centre = plate_centre_mm(plate)
        T_err = sample_placement_error(cfg.perturbation, placement_rng, centre)
        T_BP = world.place_plate(plate, hm, T_err)
        if recorder is not None:
            recorder.log_plate(plate, T_BP)
        inspector = world.inspector
        u0 = ideal_contact_pose(T_BP, plate, cfg.line, cfg.location, tc.contact, tc.window)  # the true ideal
        jobs = [(axis, v) for axis in AXES for v in getattr(cfg.sweep, axis)]
        bar = tqdm(jobs, desc="press", unit="press", disable=not cfg.progress)
        accepted = 0
        for axis, value in bar:
            delta = np.zeros(5)
            delta[{"x_mm": 0, "y_mm": 1, "depth_mm": 2, "roll_deg": 3, "pitch_deg": 4}[axis]] = value
            u = perturbed_pose(u0, T_BP, delta)
            caption = f"{axis} {value:+g}"
            record = {"axis": axis, "offset": value, "u_commanded": np.round(u, 5).tolist()}
            try:
                res = world.press(u)
            except (UnsafeContactError, IKError) as exc:
                record["error"] = str(exc)
                tile_img = tile(np.zeros((tc.sensor.height_px, tc.sensor.width_px), np.uint8), None, caption)
            else:
                insp = inspector.inspect(res.frame.image, plate, res.T_PS_true, cfg.line, ideal)
                accepted += insp.acceptable
                record |= {"defects": insp.counts, "acceptable": insp.acceptable,
                           "force_n": round(res.frame.force_n, 4),
                           "T_BS_measured": np.round(res.T_BS_measured, 5).tolist()}
                if recorder is not None:
                    recorder.log_press(res, insp, caption, world.robot, world.client)
                tile_img = tile(res.frame.image, insp, caption)
            records.append(record)
            if not rows or rows[-1][0] != axis:
                rows.append((axis, []))
            rows[-1][1].append(tile_img)
            bar.set_postfix(accepted=f"{accepted}/{len(records)}")
    if recorder is not None:
        recorder.close()
    _ok, png = cv2.imencode(".png", contact_sheet([r[1] for r in rows]))
    (out / "contact_sheet.png").write_bytes(png.tobytes())
    summary = {
        "plate_id": plate.plate_id, "line": cfg.line, "location": cfg.location, "seed": cfg.seed,
        "perturbation": cfg.perturbation.name, "placement_error": placement_error_vector(T_err, centre),
        "accepted": accepted, "presses": records,
    }
    atomic_write_json(out / "press.json", summary, sort_keys=False)
    return summary
