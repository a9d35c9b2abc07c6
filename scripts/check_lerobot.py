"""Load a braille-twin dataset with LeRobot's own ``LeRobotDataset`` and check what a LeRobot user sees.

Runs in an environment with ``lerobot-dataset`` installed (``scripts/check_lerobot.sh`` makes one
beside the project's: its pins — numpy < 2.3, OpenCV < 4.13 — would downgrade the project's own).
Exits non-zero, naming the check, when the dataset does not load as LeRobot expects::

    .venv-lerobot/bin/python scripts/check_lerobot.py outputs/pipeline/collect/dataset
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def main() -> int:
    """Load ``argv[1]`` with LeRobotDataset; print what it sees, or each failed check (exit status 1)."""
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "outputs/pipeline/collect/dataset").resolve()
    try:
        from lerobot.datasets.lerobot_dataset import LeRobotDataset
    except ImportError:  # lerobot-dataset 0.4.4 installs the package as ``ledataset``
        from ledataset.datasets.lerobot_dataset import LeRobotDataset
    info = json.loads((root / "meta" / "info.json").read_text())
    ds = LeRobotDataset("local/braille-twin", root=root)
    problems = []
    if (ds.num_episodes, ds.num_frames) != (info["total_episodes"], info["total_frames"]):
        problems.append(f"counts: LeRobot sees {ds.num_episodes} episodes / {ds.num_frames} frames, info.json says "
                        f"{info['total_episodes']} / {info['total_frames']}")
    for i in (0, ds.num_frames - 1):
        item = ds[i]
        if not isinstance(item["task"], str) or not item["task"]:
            problems.append(f"frame {i}: item['task'] is {item['task']!r}, not the task text")
        if tuple(item["observation.image"].shape) != (1, 400, 700):
            shape = tuple(item["observation.image"].shape)
            problems.append(f"frame {i}: observation.image {shape}, expected (1, 400, 700)")
    numeric = [k for k, f in info["features"].items() if f["dtype"] not in ("string", "image")]
    missing = sorted(set(numeric) - set(ds.meta.stats))
    if missing:
        problems.append(f"stats.json lacks numeric features {missing}")
    for p in problems:
        print(f"LeRobot check FAILED: {p}", file=sys.stderr)
    if not problems:
        print(f"LeRobotDataset loads {root}: {ds.num_episodes} episodes, {ds.num_frames} frames, "
              f"task {ds[0]['task']!r}, stats for every numeric feature")
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main())
