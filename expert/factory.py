"""The dataset factory: shards of demonstration groups, crash-safe, resumable, merged into one dataset.

Work is split by *collection* (one placement of one plate): shard i of n takes the collections whose
index ≡ i (mod n). Every random draw comes from a seed derived from ``(seed, collection)`` for the
placement and ``(seed, collection, line, location)`` for a group, and the robot starts every group
from its rest pose, so a group's data depend neither on the sharding nor on what ran before it:
resuming a shard, or collecting with another ``n_shards``, gives the same dataset byte for byte.

On disk (``<out_dir>/``)::

    shards/shard-003/groups/c005-l1-k07.parquet   one finished group (renamed into place when complete)
    shards/shard-003/manifest.json               written last: the shard is complete (checksums of its groups)
    shards/shard-003/recording-000.rrd           the rerun recording of that run of the shard
                                                 (``recording-001.partial.rrd``: a run killed on the way)
    shards/shard-003/.lock                       held (flock) by the process collecting the shard
    dataset/                                     the merged dataset (expert.dataset), renamed into place
    summary.json                                 counts beside the paper's, timings
    run_config.json                              the config that made all this (common.stamp)

A run killed at any moment leaves finished group files, possibly an orphaned ``*.tmp`` (ignored and
removed), and no manifest; re-running the *same config* skips finished shards and groups. A re-run
with another config (seed, design, n_shards, twin, …) stops and names the fields that differ
(``overwrite=true`` starts afresh); a second process collecting the same shard is refused.
"""

from __future__ import annotations

import json
import logging
import os
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pyarrow as pa
from omegaconf import OmegaConf
from tqdm import tqdm

from common.io import atomic_write_json, flocked, sha256, verify_checksums
from common.provenance import git_commit, package_versions
from common.stamp import claim, fingerprint
from common.workers import in_workers
from expert.config import CollectAppConfig
from expert.dataset import (
    DATA_FILE,
    FRAME_SCHEMA,
    DatasetError,
    atomic_write_table,
    encode_png,
    read_table,
    validate_dataset,
    write_dataset,
)
from expert.design import Collection, collections, locations
from expert.expert import GroupResult, ScriptedExpert
from plates.builder import corpus_plate
from plates.io import plate_to_dict
from twin.factory import make_twin
from twin.inspector import DEFECTS
from twin.kinematics import pose_delta
from twin.perturbation import placement_error_vector, plate_centre_mm, sample_placement_error
from twin.recording import TwinRecorder

log = logging.getLogger(__name__)
GROUP_SCHEMA = FRAME_SCHEMA.append(pa.field("group.accepted", pa.bool_())) \
    .append(pa.field("group.x_mm", pa.float64())) \
    .append(pa.field("group.placement_error", pa.list_(pa.float64(), 6))) \
    .append(pa.field("group.reason", pa.string()))
PAPER = {"groups": 1040, "images": 2426, "accepted": 1040, "rejected": 1386}


def shard_dir(root: Path, shard: int) -> Path:
    """Folder of one shard."""
    return root / "shards" / f"shard-{shard:03d}"


def group_name(c: Collection, line: int, k: int) -> str:
    """File name of a group."""
    return f"c{c.index:03d}-l{line}-k{k:02d}.parquet"


def collect_fingerprint(cfg: CollectAppConfig) -> dict:
    """What the collection's data depend on (:mod:`common.stamp`): all but the work split and the views."""
    return fingerprint(cfg, exclude=("shard", "jobs", "merge", "validate", "record", "record_depth"))


def claim_collection(cfg: CollectAppConfig, root: Path) -> bool:
    """Record (or check) the config of the collection in ``root``; ``True`` when it resumes one."""
    return claim(root, "collect", collect_fingerprint(cfg), cfg.overwrite)


@contextmanager
def shard_lock(root: Path, shard: int):
    """Hold the shard's lock for the duration (a second process on the same shard is refused)."""
    sdir = shard_dir(root, shard)
    sdir.mkdir(parents=True, exist_ok=True)
    with flocked(sdir / ".lock") as held:
        if not held:
            raise RuntimeError(f"shard {shard} of {root} is being collected by another process (it holds "
                               f"{sdir / '.lock'}); wait for it to finish, or collect into another out_dir")
        yield


def _seed(*parts: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(p) for p in parts]))


def group_table(g: GroupResult, c: Collection, seed: int, placement: dict) -> pa.Table:
    """The rows of one group (frames, plus the group columns the merge needs)."""
    n = len(g.attempts)
    u_star = g.u_star if g.accepted else None
    rows = {name: [] for name in GROUP_SCHEMA.names}
    perr = [placement[k] for k in ("x_mm", "y_mm", "height_mm", "roll_deg", "pitch_deg", "yaw_deg")]
    for t, a in enumerate(g.attempts):
        last = t == n - 1
        if u_star is None:
            action = [float("nan")] * 6
        else:
            action = [0.0] * 6 if last else pose_delta(a.u, u_star).tolist()
        r = a.result
        rows["observation.image"].append({"bytes": encode_png(r.frame.image), "path": None})
        rows["observation.state"].append(np.asarray(a.u, np.float32).tolist())
        rows["action"].append(action)
        rows["quality"].append(1.0 if (g.accepted and last) else 0.0)
        rows["observation.pose_measured"].append(r.T_BS_measured.astype(np.float32).ravel().tolist())
        rows["defects"].append([a.inspection.counts[d] for d in DEFECTS])
        rows["plate_id"].append(g.plate_id)
        rows["split"].append(c.split)
        rows["line"].append(g.line)
        rows["location"].append(g.location)
        rows["attempt"].append(t)
        rows["collection"].append(c.index)
        rows["seed"].append(seed)
        rows["sim.T_PS"].append(r.T_PS_true.ravel().tolist())
        rows["sim.noise_window"].append(list(r.frame.noise_window))
        rows["sim.force_n"].append(r.frame.force_n)
        rows["timestamp"].append(float(t))
        rows["frame_index"].append(t)
        rows["episode_index"].append(-1)  # assigned at merge
        rows["index"].append(-1)
        rows["task_index"].append(0)
        rows["group.accepted"].append(g.accepted)
        rows["group.x_mm"].append(g.x_mm)
        rows["group.placement_error"].append(perr)
        rows["group.reason"].append(g.reason)
    return pa.table(rows, schema=GROUP_SCHEMA)


def collect_shard(cfg: CollectAppConfig, root: Path, shard: int) -> dict:
    """Collect (or finish) one shard; returns its manifest (the caller has claimed ``root``)."""
    with shard_lock(root, shard):
        return _collect_shard(cfg, root, shard)


def _shard_in_worker(cfg: CollectAppConfig, root: Path, shard: int, threads: int) -> dict:
    """:func:`collect_shard` in a worker process that shares the cores with others (OpenCV's threads capped)."""
    import cv2

    cv2.setNumThreads(threads)
    return collect_shard(cfg, root, shard)


def collect_shards(cfg: CollectAppConfig, root: Path) -> list[dict]:
    """Collect (or finish) every shard of ``cfg`` into ``root``; returns their manifests in shard order.

    The shards are shared out over ``cfg.jobs`` worker processes (:func:`common.workers.in_workers`),
    each collecting whole shards with its own lock, twin and recording; with one job (or one shard)
    this process collects them in turn. The groups do not depend on which process collects them.
    """
    n = max(1, min(cfg.jobs, cfg.n_shards))
    if n == 1:
        return [collect_shard(cfg, root, s) for s in range(cfg.n_shards)]
    threads = max(1, (os.cpu_count() or n) // n)
    return in_workers(n, _shard_in_worker, ((cfg, root, s, threads) for s in range(cfg.n_shards)))


def _collect_shard(cfg: CollectAppConfig, root: Path, shard: int) -> dict:
    sdir = shard_dir(root, shard)
    manifest_path = sdir / "manifest.json"
    if manifest_path.is_file():
        log.info("shard %d already complete: %s", shard, manifest_path)
        return json.loads(manifest_path.read_text())
    gdir = sdir / "groups"
    gdir.mkdir(parents=True, exist_ok=True)
    for tmp in gdir.glob(".*.tmp"):  # left by a killed run
        tmp.unlink()
    work = [c for c in collections(cfg.design) if c.index % cfg.n_shards == shard]
    todo = [(c, line, k) for c in work for line in cfg.design.lines for k in range(cfg.design.locations_per_line)]
    done = {p.name for p in gdir.glob("*.parquet")}
    t0 = time.perf_counter()
    runs = len(list(sdir.glob("recording-*.rrd")))  # finished and partial ones: each run gets its own number
    recorder = (TwinRecorder(sdir / f"recording-{runs:03d}.rrd", recording_id=f"collect-seed{cfg.seed}-shard{shard}"
                             f"-run{runs}") if cfg.record else None)
    tc = cfg.twin
    counts = {"groups": 0, "images": 0, "accepted": 0, "unaccepted": 0, "resumed": 0}
    bar = tqdm(total=len(todo), desc=f"shard {shard}", unit="group", disable=not cfg.progress,
               position=shard % cfg.jobs if cfg.shard is None else None)
    with make_twin(tc, cfg.perturbation, noise_seed=cfg.seed) as world:
        expert = ScriptedExpert(cfg.expert, tc.contact, world.inspector)
        for c in work:
            remaining = [(line, k) for (cc, line, k) in todo if cc is c and group_name(c, line, k) not in done]
            skipped = cfg.design.locations_per_line * len(cfg.design.lines) - len(remaining)
            counts["resumed"] += skipped
            bar.update(skipped)
            if not remaining:
                continue
            plate, hm = corpus_plate(c.plate_id)
            centre = plate_centre_mm(plate)
            T_err = sample_placement_error(cfg.perturbation, _seed(cfg.seed, c.index, 1 << 20), centre)
            T_BP = world.place_plate(plate, hm, T_err)
            placement = placement_error_vector(T_err, centre)
            if recorder is not None:
                recorder.log_plate(plate, T_BP, name=f"plate_c{c.index:03d}")
            for line, k in remaining:
                xs = locations(plate, line, cfg.design.locations_per_line, tc.window.width_mm)
                rng = _seed(cfg.seed, c.index, line, k)
                world.rng = rng
                world.reset_robot()
                group = expert.solve(world, plate, line, k, float(xs[k]), rng)
                atomic_write_table(gdir / group_name(c, line, k), group_table(group, c, cfg.seed, placement))
                counts["groups"] += 1
                counts["images"] += len(group.attempts)
                counts["accepted" if group.accepted else "unaccepted"] += 1
                if recorder is not None:
                    for t, a in enumerate(group.attempts):
                        recorder.log_press(a.result, a.inspection,
                                           f"{c.plate_id} c{c.index} l{line} k{k} t{t}", world.robot, world.client,
                                           depth=cfg.record_depth)
                bar.update(1)
                bar.set_postfix(accept=f"{counts['accepted'] / max(counts['groups'], 1):.0%}",
                                img_per_group=f"{counts['images'] / max(counts['groups'], 1):.2f}")
    bar.close()
    if recorder is not None:
        recorder.close()
    files = sorted(p.name for p in gdir.glob("*.parquet"))
    expected = sorted(group_name(c, line, k) for c, line, k in todo)
    if files != expected:
        raise DatasetError(f"shard {shard}: {len(set(expected) - set(files))} group file(s) missing after collection")
    manifest = {
        "shard": shard, "n_shards": cfg.n_shards, "seed": cfg.seed, "collections": [c.index for c in work],
        "groups": {name: sha256(gdir / name) for name in files},
        "this_run": counts, "seconds": round(time.perf_counter() - t0, 3),
    }
    atomic_write_json(manifest_path, manifest)
    return manifest


def validate_shards(root: Path, n_shards: int | None = None) -> list[str]:
    """Problems of the shards of a collection root: missing or partial shards, corrupted group files.

    ``n_shards``: how many shards the collection has; ``None`` reads it from the shards' manifests
    (and, for a collection with none finished, from its ``run_config.json``).
    """
    problems = []
    if n_shards is None:
        n_shards = _recorded_n_shards(root)
        if n_shards is None:
            return [f"{root}: no shard manifest and no run_config.json say how many shards it has"]
    for s in range(n_shards):
        sdir = shard_dir(root, s)
        mpath = sdir / "manifest.json"
        if not mpath.is_file():
            n = len(list((sdir / "groups").glob("*.parquet"))) if sdir.is_dir() else 0
            problems.append(f"shard {s} ({sdir}): partial — no manifest.json ({n} group file(s) so far); "
                            "re-run it to finish" if sdir.is_dir() else f"shard {s} ({sdir}): missing")
            continue
        m = json.loads(mpath.read_text())
        problems += verify_checksums(sdir / "groups", m["groups"], label=f"shard {s}: group file ")
    return problems


def _recorded_n_shards(root: Path) -> int | None:
    counts = set()
    for m in sorted((root / "shards").glob("shard-*/manifest.json")):
        try:
            counts.add(int(json.loads(m.read_text())["n_shards"]))
        except (OSError, ValueError, KeyError) as exc:
            raise DatasetError(f"{m}: unreadable shard manifest ({exc})") from None
    if len(counts) > 1:
        raise DatasetError(f"{root}: shard manifests disagree on n_shards ({sorted(counts)})")
    if counts:
        return counts.pop()
    from common.stamp import read_stamp

    rec = read_stamp(root)
    return None if rec is None or "n_shards" not in rec.get("config", {}) else int(rec["config"]["n_shards"])


def _versions() -> dict:
    out = package_versions()
    from plates.translate import liblouis_version

    out["liblouis"] = liblouis_version()
    return out


def merge(cfg: CollectAppConfig, root: Path) -> Path:
    """Merge all complete shards into ``<root>/dataset`` (atomically); returns its path."""
    problems = validate_shards(root, cfg.n_shards)
    if problems:
        raise DatasetError("cannot merge: " + "; ".join(problems))
    parts = []
    for s in range(cfg.n_shards):
        gdir = shard_dir(root, s) / "groups"
        parts += [read_table(p) for p in sorted(gdir.glob("*.parquet"))]
    if not parts:
        raise DatasetError(f"cannot merge: no group files under {root / 'shards'}")
    table = pa.concat_tables(parts)
    order = np.lexsort((np.array(table.column("attempt").to_pylist()), np.array(table.column("location").to_pylist()),
                        np.array(table.column("line").to_pylist()), np.array(table.column("collection").to_pylist())))
    table = table.take(pa.array(order))
    accepted = np.array(table.column("group.accepted").to_pylist())
    frames = table.filter(pa.array(accepted))
    unaccepted = table.filter(pa.array(~accepted)).select(FRAME_SCHEMA.names)
    n_unaccepted = len({k for k in zip(*(unaccepted.column(n).to_pylist() for n in ("collection", "line", "location")),
                                       strict=True)})
    plates = sorted(set(frames.column("plate_id").to_pylist()) | set(unaccepted.column("plate_id").to_pylist()))
    provenance = {
        "config": OmegaConf.to_container(OmegaConf.structured(cfg), resolve=True),
        "seed": cfg.seed, "seeding": "placement: SeedSequence([seed, collection, 2**20]); group: SeedSequence([seed, "
        "collection, line, location]); sensor noise bank: seed",
        "git_commit": git_commit(), "versions": _versions(),
        "plates": {pid: plate_to_dict(corpus_plate(pid)[0]) for pid in plates},
        "re_render": "twin.sensor.TactileSensor(config.twin.sensor, noise_seed=seed).render(twin.fabrication."
        "printed(plate, height_map(plate), config.perturbation.plate), sim.T_PS, None, "
        "noise_window=sim.noise_window).image == observation.image",
    }
    return write_dataset(root / "dataset", frames, unaccepted, provenance, {"unaccepted_groups": n_unaccepted})


def summarise(root: Path, seconds: float | None = None) -> dict:
    """``summary.json``: counts of the merged dataset beside the paper's, and timings."""
    ds = root / "dataset"
    info = json.loads((ds / "meta" / "info.json").read_text())
    frames = read_table(ds / DATA_FILE)
    q = np.array(frames.column("quality").to_pylist())
    split = np.array(frames.column("split").to_pylist())
    ours = {"groups": info["total_episodes"], "images": info["total_frames"], "accepted": int((q == 1).sum()),
            "rejected": int((q == 0).sum()), "unaccepted_groups": info["unaccepted_groups"]}
    ours["images_per_group"] = round(ours["images"] / max(ours["groups"], 1), 3)
    per_split = {s: {"groups": int(((split == s) & (q == 1)).sum()), "images": int((split == s).sum())}
                 for s in ("train", "validation", "test")}
    summary = {"ours": ours, "paper": PAPER | {"images_per_group": round(2426 / 1040, 3)}, "splits": per_split,
               "dataset": str(ds), "seconds": seconds}
    atomic_write_json(root / "summary.json", summary)
    return summary


def try_merge_when_complete(cfg: CollectAppConfig, root: Path) -> Path | None:
    """After a shard of a multirun: merge if every shard is complete and nobody else is merging."""
    if validate_shards(root, cfg.n_shards):
        return None
    # a lock, not a file's existence: a merger that is killed releases it (a left-over lock file from one
    # used to stop every later shard from merging, silently)
    with flocked(root / ".merge.lock") as held:
        return merge(cfg, root) if held else None  # not held: another shard is merging now


def collect_all(cfg: CollectAppConfig, root: Path) -> dict:
    """Collect (or finish) every shard of ``cfg`` into ``root``, merge them and summarise; returns the summary."""
    claim_collection(cfg, root)
    t0 = time.perf_counter()
    collect_shards(cfg, root)
    merge(cfg, root)
    return summarise(root, round(time.perf_counter() - t0, 2))


def validate(target: Path) -> list[str]:
    """Problems of a merged dataset (``meta/info.json``) or of a collection folder's shards (``shards/``).

    A collection folder's shard count is the one its manifests record, not the config's.
    """
    if (target / "meta" / "info.json").is_file():
        return validate_dataset(target)
    if (target / "shards").is_dir():
        return validate_shards(target)
    return [f"{target}: neither a dataset (meta/info.json) nor a collection folder (shards/)"]
