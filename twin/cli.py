"""``braille-press``: press one plate location over a grid of perturbations; a contact sheet + rerun.

    braille-press                                   # en01, line 0, location 1, no placement error
    braille-press plate_id=zh03 line=2 location=4 out_dir=outputs/press
    braille-press perturbation=paper seed=3         # a random placement error from the profile
    python -m twin 'sweep.depth_mm=[-0.4,0.0,0.4]' twin.sensor.spread_mm=0.6

Rows of ``contact_sheet.png`` vary one of depth, roll, pitch, x, y around the ideal contact of the
location (the other four at their ideal values); each tile is the paper's 8-bit image with the
inspector's markers (green ok, red missing, orange incomplete, magenta merged, blue deformed,
yellow spurious) and its verdict. ``press.json`` lists every press; ``press.rrd`` records them.
"""

from __future__ import annotations

import logging
from pathlib import Path

import cv2
import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf
from tqdm import tqdm

from plates.builder import corpus_plate
from plates.corpus import corpus
from plates.hydra_app import output_dir, to_object
from plates.io import atomic_write_json, load_heightmap, load_plate
from plates.layout import Plate
from twin.config import PressAppConfig, register_configs
from twin.contact import ideal_contact_pose, ideal_T_PS, perturbed_pose
from twin.inspector import Inspection, Inspector
from twin.perturbation import placement_error_vector, plate_centre_mm, sample_placement_error
from twin.recording import STATUS_COLOURS, TwinRecorder
from twin.world import IKError, TwinWorld, UnsafeContactError

log = logging.getLogger(__name__)
register_configs()
AXES = ("depth_mm", "roll_deg", "pitch_deg", "x_mm", "y_mm")


def load_or_build_plate(plate_id: str, plate_dir: str | None) -> tuple[Plate, object]:
    """A plate and its height map: from a ``braille-plates`` directory, else built from the corpus."""
    if plate_dir is not None:
        d = Path(plate_dir) / plate_id if (Path(plate_dir) / plate_id).is_dir() else Path(plate_dir)
        return load_plate(d), load_heightmap(d / "heightmap.npz")
    if plate_id not in corpus():
        raise ValueError(f"plate_id={plate_id!r}: not a corpus plate ({list(corpus())}); give plate_dir=...")
    return corpus_plate(plate_id)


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


def run(cfg: PressAppConfig, out: Path) -> dict:
    """Do the sweep; write ``contact_sheet.png``, ``press.json`` and ``press.rrd`` into ``out``."""
    plate, hm = load_or_build_plate(cfg.plate_id, cfg.plate_dir)
    root = np.random.SeedSequence(cfg.seed)
    placement_rng, press_rng = (np.random.default_rng(s) for s in root.spawn(2))
    tc = cfg.twin
    recorder = TwinRecorder(out / "press.rrd", recording_id=f"press-{plate.plate_id}-{cfg.seed}")
    rows, records = [], []
    with TwinWorld(tc.world, tc.sensor, tc.contact, cfg.perturbation, rng=press_rng, noise_seed=cfg.seed) as world:
        centre = plate_centre_mm(plate)
        T_err = sample_placement_error(cfg.perturbation, placement_rng, centre)
        T_BP = world.place_plate(plate, hm, T_err)
        recorder.log_plate(plate, T_BP)
        inspector = Inspector(tc.inspector, tc.sensor.width_px, tc.sensor.height_px, tc.sensor.width_mm,
                              tc.sensor.height_mm)
        ideal = ideal_T_PS(plate, cfg.line, cfg.location, tc.contact)
        u0 = ideal_contact_pose(T_BP, plate, cfg.line, cfg.location, tc.contact)  # the true ideal (oracle)
        jobs = [(axis, v) for axis in AXES for v in getattr(cfg.sweep, axis)]
        bar = tqdm(jobs, desc="press", unit="press")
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
                recorder.log_press(res, insp, caption, world.robot, world.client)
                tile_img = tile(res.frame.image, insp, caption)
            records.append(record)
            if not rows or rows[-1][0] != axis:
                rows.append((axis, []))
            rows[-1][1].append(tile_img)
            bar.set_postfix(accepted=f"{accepted}/{len(records)}")
    recorder.close()
    width = max(len(r[1]) for r in rows)
    blank = np.zeros_like(rows[0][1][0])
    sheet = np.vstack([np.hstack(r[1] + [blank] * (width - len(r[1]))) for r in rows])
    _ok, png = cv2.imencode(".png", sheet)
    (out / "contact_sheet.png").write_bytes(png.tobytes())
    summary = {
        "plate_id": plate.plate_id, "line": cfg.line, "location": cfg.location, "seed": cfg.seed,
        "perturbation": cfg.perturbation.name, "placement_error": placement_error_vector(T_err, centre),
        "accepted": accepted, "presses": records,
    }
    atomic_write_json(out / "press.json", summary, sort_keys=False)
    return summary


@hydra.main(version_base="1.3", config_path="pkg://conf", config_name="press")
def _app(cfg: DictConfig) -> None:
    app = to_object(cfg, PressAppConfig)
    out = output_dir(app.out_dir)
    log.debug("config:\n%s", OmegaConf.to_yaml(cfg))
    summary = run(app, out)
    print(f"{summary['accepted']}/{len(summary['presses'])} presses acceptable; wrote {out / 'contact_sheet.png'}, "
          f"{out / 'press.json'} and {out / 'press.rrd'}")


def main() -> None:
    """Console-script entry point."""
    _app()


if __name__ == "__main__":
    main()
