"""Reading benchmarks (JSON): reconstruction ms per line, lockstep vs line-by-line, and the full reading run.

    .venv/bin/python -m benchmarks.read [--policy outputs/pipeline/train/policy.pt] [--lines 2] [--jobs 1,2] \
        [--error-model outputs/pipeline/read/cell_errors.json] [--plate-dir outputs/pipeline/plates]

* ``reconstruct_ms_per_line``: fusion + refinement + cell organisation + decoding of one line's
  retained set (en06 line 0, ideal contacts), median of repeats (target ≤ 20 ms).
* ``lockstep``: en06's first ``--lines`` lines read with the four policy strategies, measured side by
  side in one process: line by line with batch-1 policy calls (the loop before batching) against
  all lines in lockstep with the policy's fixed batches (:func:`learn.closed_loop.loop.read_lines`).
* ``reading``: ``braille-read`` as the main job runs it (all five strategies, the ten online plates,
  figures and recordings), in a fresh process per ``--jobs`` value, wall time from the command
  line; target ≤ 120 s on 2 cores. Pass the main job's ``--error-model`` and ``--plate-dir`` to time
  what its read stage times (else the validation plates are read first to learn the error model, and
  the plates are built in each worker; ``reading_s`` is the online plates alone either way).
  ``--override`` passes braille-read overrides (a smaller reading: ``--override 'plates=[en06]'``).

Without a checkpoint the policy is randomly initialised: it never accepts, so every location takes
``t_max`` presses (slower than a trained policy); pass the main job's ``policy.pt`` for the real mix.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
import torch  # noqa: E402

from benchmarks.host import host  # noqa: E402
from learn import checkpoint  # noqa: E402
from learn.closed_loop.config import ReadAppConfig  # noqa: E402
from learn.closed_loop.loop import LineJob, ReadConfig, read_line, read_lines  # noqa: E402
from learn.closed_loop.policy import Policy  # noqa: E402
from learn.closed_loop.reconstruction import reconstruct_line  # noqa: E402
from learn.closed_loop.strategies import make_strategy  # noqa: E402
from learn.model import MultiHeadPolicy  # noqa: E402
from plates.builder import corpus_plate  # noqa: E402
from twin.perturbation import PerturbationConfig  # noqa: E402
from twin.world import TwinWorld  # noqa: E402

POLICY_STRATEGIES = ("single", "retry", "position", "full")


def _checkpoint(path: str | None, tmp: Path) -> str:
    if path:
        return path
    m = MultiHeadPolicy(5, pretrained=None)
    checkpoint.save(tmp / "random.pt", {"components": ["x_mm", "y_mm", "z_mm", "roll_deg", "pitch_deg"],
                                        "input_size": [224, 128], "s": [0.3] * 5, "model": m.state_dict()})
    return str(tmp / "random.pt")


def _lockstep(ck: dict, lines: int) -> dict:
    plate, hm = corpus_plate("en06")
    out = {}
    with TwinWorld(perturbation=PerturbationConfig(), rng=np.random.default_rng(0)) as w:
        w.place_plate(plate, hm)
        policy = Policy(ck, batch_size=1)  # the loop before batching: one image per call
        n, t0 = 0, time.perf_counter()
        for s in POLICY_STRATEGIES:
            reader = make_strategy(s, policy)
            for j in range(lines):
                n += len(read_line(w, plate, j, reader, ReadConfig(), np.random.default_rng([j, 13]), (j, 11)).retained)
        out["line_by_line_batch1"] = {"locations": n, "locations_per_s": round(n / (time.perf_counter() - t0), 2)}
        policy = Policy(ck, batch_size=8)
        jobs = [LineJob(w, plate, j, make_strategy(s, policy), (j, 11), np.random.default_rng([j, 13]))
                for s in POLICY_STRATEGIES for j in range(lines)]
        t0 = time.perf_counter()
        read_lines(jobs, ReadConfig())
        n = sum(len(j.reading.retained) for j in jobs)
        out["lockstep_batch8"] = {"locations": n, "locations_per_s": round(n / (time.perf_counter() - t0), 2)}
    out["speedup"] = round(out["lockstep_batch8"]["locations_per_s"] / out["line_by_line_batch1"]["locations_per_s"], 2)
    return out


def _reading(policy: str, jobs: int, out: Path, extra: list[str]) -> dict:
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "learn.closed_loop", f"policy={policy}", f"out_dir={out}",
                           f"jobs={jobs}", "progress=false", f"hydra.run.dir={out}.hydra-run", *extra],
                          capture_output=True, text=True)  # Hydra's run folder outside out_dir, which must be new
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"braille-read failed:\n{proc.stderr[-3000:]}")
    table = json.loads((out / "table2.json").read_text())
    return {"wall_s": round(wall, 1), "reading_s": table["seconds"]["reading"], "presses": table["presses"],
            "locations": sum(m["n_locations"] for m in table["strategies"].values()),
            "table2": {k: [m["tactile_quality"], m["reconstruction"]["all"], m["line_accuracy"]]
                       for k, m in table["strategies"].items()}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--policy", default=None)
    parser.add_argument("--lines", type=int, default=2)
    parser.add_argument("--jobs", default="2", help="comma-separated jobs= values for the full reading run")
    parser.add_argument("--error-model", default=None, help="the main job's cell_errors.json (else learnt first)")
    parser.add_argument("--plate-dir", default=None, help="prebuilt plates (the main job's plates/)")
    parser.add_argument("--override", action="append", default=[],
                        help="a braille-read override for the reading run (repeatable; then no target is checked)")
    parser.add_argument("--skip-reading", action="store_true")
    args = parser.parse_args()
    result = {"benchmark": "read", "host": host(), "cpus": os.cpu_count(), "threads": torch.get_num_threads(),
              "policy": args.policy or "random initialisation"}
    with tempfile.TemporaryDirectory() as tmp:
        ck_path = _checkpoint(args.policy, Path(tmp))
        ck = checkpoint.load(ck_path)
        plate, hm = corpus_plate("en06")
        cfg = ReadAppConfig(plates=["en06"])
        with TwinWorld(perturbation=PerturbationConfig(), rng=np.random.default_rng(0)) as w:
            w.place_plate(plate, hm)
            reading = read_line(w, plate, 0, make_strategy("oracle"), ReadConfig(), np.random.default_rng(0), (0, 11))
            times = []
            for _ in range(10):
                t0 = time.perf_counter()
                lr = reconstruct_line(w, plate, reading, cfg)
                times.append(time.perf_counter() - t0)
        result["reconstruct_ms_per_line"] = round(statistics.median(times) * 1000, 2)
        result["reconstruct_exact"] = lr.exact
        result["reconstruct_target_ms"] = 20
        result["lockstep"] = _lockstep(ck, args.lines)
        if not args.skip_reading:
            extra = [f"decode.error_model={args.error_model}"] if args.error_model else []
            extra += [f"plate_dir={args.plate_dir}"] if args.plate_dir else []
            result["reading_overrides"] = extra + args.override
            result["reading"] = {f"jobs={j}": _reading(ck_path, int(j), Path(tmp) / f"read{j}", extra + args.override)
                                 for j in args.jobs.split(",")}
            runs = result["reading"].values()
            default = f"jobs={ReadAppConfig().jobs}"
            if default in result["reading"] and not args.override:
                result["reading_target"] = {"wall_s": 120, "at": default,
                                            "met": result["reading"][default]["wall_s"] <= 120}
            tables = [r["table2"] for r in runs]
            result["reading_same_table2_for_every_jobs"] = all(t == tables[0] for t in tables)
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
