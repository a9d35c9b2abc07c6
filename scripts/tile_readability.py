"""How much a single retained tile can read on its own: the measurement behind issue 14's diagnosis.

    .venv/bin/python scripts/tile_readability.py outputs/pipeline/read [single retry ...]

For every retained tile of a ``braille-read`` run (``<read out_dir>/retained/<strategy>/*.npz``), the
line is reconstructed from that tile *alone* with the run's own fusion, refinement and cell reader
(``run_config.json``), and its cells that the tile shows whole (cell centre more than 2.5 mm inside the
window's x extent) are compared with the plate. On the physical plates a defective image "usually
costs its cells" (reconstruction tracks tactile quality); if a twin tile reads its cells right whether
or not the inspector calls it defective, the overlap and max-fusion have nothing to rescue, and the
twin's images are easier than the world's. Split by the inspector's verdict when the retained sets
carry it (``acceptable``; ``defects``: by each defect class too). Prints JSON: per strategy,
cells shown, cells wrong (dots missed / added), and the fused line's own errors for comparison.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from learn.closed_loop.config import ReadAppConfig
from learn.closed_loop.reconstruction import read_tiles
from learn.closed_loop.retained import load_retained
from plates.builder import load_or_build_plate
from twin.inspector import DEFECTS
from twin.kinematics import invert
from twin.world import TwinWorld


def _config(read_dir: Path) -> ReadAppConfig:
    """The run's reconstruction settings: its stamped (dotted) fields over the app's defaults."""
    from omegaconf import OmegaConf

    from common.app import to_object

    base = OmegaConf.structured(ReadAppConfig)
    stamped = json.loads((read_dir / "run_config.json").read_text())["config"]
    for key, value in stamped.items():
        if key.split(".")[0] in ("fusion", "refine", "cells", "plate_dir") or key.startswith(("twin.window.",
                                                                                              "twin.world.")):
            OmegaConf.update(base, key, value, merge=False)
    return to_object(base, ReadAppConfig)


def main() -> None:
    """Print the measurement as JSON."""
    read_dir = Path(sys.argv[1])
    cfg = _config(read_dir)
    strategies = sys.argv[2:] or [p.name for p in sorted((read_dir / "retained").iterdir())]
    world = TwinWorld(cfg.twin.world)
    window = cfg.twin.window
    out = {}
    for strategy in strategies:
        acc = {"acceptable": np.zeros(4, int), "defective": np.zeros(4, int), "unknown": np.zeros(4, int)}
        fused_wrong = cells = 0
        for f in sorted((read_dir / "retained" / strategy).glob("*_l*.npz")):
            pid, line_no = f.stem.rsplit("_l", 1)
            plate, _hm = load_or_build_plate(pid, cfg.plate_dir, window)
            Tinv = invert(world.nominal_plate_pose(plate))
            line_index = int(line_no)
            truth = [c.mask for c in plate.lines[line_index].cells]

            def read(tiles, plate=plate, line_index=line_index, truth=truth):
                m = read_tiles(tiles, plate, line_index, cfg, window)[0]  # the run's own reconstruction
                return (m + [0] * len(truth))[:len(truth)]

            d = load_retained(f)
            tiles = [(im, Tinv @ T) for im, T in zip(d["images"], d["T_BS"], strict=True)]
            verdicts = d["acceptable"] if "acceptable" in d else [None] * len(tiles)
            defects = d["defects"] if "defects" in d else [None] * len(tiles)
            fused = read(tiles)
            fused_wrong += sum(a != b for a, b in zip(fused, truth, strict=True))
            cells += len(truth)
            for tile, ok, counts in zip(tiles, verdicts, defects, strict=True):
                m = read([tile])
                keys = ["unknown" if ok is None else ("acceptable" if ok else "defective")]
                if counts is not None:  # and by each defect class the tile shows (a tile may show several)
                    keys += [f"with_{name}" for name, n in zip(DEFECTS, counts, strict=True) if n]
                    if list(np.flatnonzero(counts)) == [DEFECTS.index("incomplete")]:
                        keys.append("only_incomplete")
                for k, c in enumerate(plate.lines[line_index].cells):
                    if abs(c.x_mm - tile[1][0, 3]) < window.width_mm / 2 - 2.5:  # shown whole by this tile
                        for key in keys:
                            acc.setdefault(key, np.zeros(4, int))
                            acc[key] += [1, m[k] != truth[k], bool(truth[k] & ~m[k]), bool(m[k] & ~truth[k])]
        out[strategy] = {
            "fused_cells": cells, "fused_cells_wrong_pct": round(100 * fused_wrong / max(cells, 1), 2),
            **{k: {"cells_shown": int(v[0]), "wrong_pct": round(100 * v[1] / max(v[0], 1), 2),
                   "with_missed_dots": int(v[2]), "with_added_dots": int(v[3])} for k, v in acc.items() if v[0]},
        }
    world.close()
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
