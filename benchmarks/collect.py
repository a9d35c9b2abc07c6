"""Collection throughput (JSON): groups/min and images/s with 1 and 2 processes, measured side by side.

    .venv/bin/python -m benchmarks.collect [--experiment default|quick] [--n-shards 4] [--multirun]

The runs collect the same design with the same seed into fresh folders (``record=false``), side by
side: one process doing every shard (``jobs=1``), and ``braille-collect``'s default, the shards
shared out over 2 worker processes (``jobs=2``); with ``--multirun`` also as a Hydra joblib
multirun with one process per shard (2 at a time). Wall time includes process start-up and the
merge; the datasets are checked to be the same bytes. Target: the paper-scale offline dataset
(1,040 groups, ``experiment=default``) in ≤ 60 s on the 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.host import host


def collect(args: list[str], out: Path) -> tuple[float, dict]:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "expert", *args, f"out_dir={out}", "record=false", "progress=false"],
                          capture_output=True, text=True, cwd=out.parent)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"collection failed:\n{proc.stderr[-3000:]}")
    return wall, json.loads((out / "summary.json").read_text())["ours"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--experiment", default="default")
    parser.add_argument("--n-shards", type=int, default=4)
    parser.add_argument("--multirun", action="store_true", help="also time a Hydra joblib multirun of the shards")
    args = parser.parse_args()
    base = [f"experiment={args.experiment}", f"n_shards={args.n_shards}"]
    result = {"benchmark": "collect", "host": host(), "experiment": args.experiment, "cpus": os.cpu_count(), "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        runs = [("1_process", [], ["jobs=1"]), ("2_jobs", [], ["jobs=2"])]
        if args.multirun:
            runs.append(("multirun_2_processes", ["-m"], [f"shard={','.join(map(str, range(args.n_shards)))}",
                                                          "hydra/launcher=joblib", "hydra.launcher.n_jobs=2",
                                                          f"hydra.sweep.dir={tmp}/sweep"]))
        sums = {}
        for name, flags, extra in runs:
            out = Path(tmp) / name
            wall, ours = collect(flags + base + extra, out)  # Hydra wants its flags before the overrides
            result["runs"][name] = {
                "wall_s": round(wall, 2), "groups": ours["groups"] + ours["unaccepted_groups"],
                "images": ours["images"],
                "groups_per_min": round(60 * (ours["groups"] + ours["unaccepted_groups"]) / wall, 1),
                "images_per_s": round(ours["images"] / wall, 2),
            }
            sums[name] = (out / "dataset" / "meta" / "checksums.json").read_text()
    result["same_dataset"] = len(set(sums.values())) == 1
    r1, r2 = result["runs"]["1_process"], result["runs"]["2_jobs"]
    result["speedup_2_over_1"] = round(r1["wall_s"] / r2["wall_s"], 2)
    result["target"] = {"groups": 1040, "wall_s": 60, "met": args.experiment == "default" and r2["wall_s"] <= 60}
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
