"""``braille-collect``: scripted-expert demonstrations → a dataset in the LeRobot v3.0 layout.

    braille-collect                                          # the paper's design: 4 shards over 2 processes, then merge
    braille-collect jobs=1                                   # the same dataset, every shard in this process
    braille-collect experiment=quick out_dir=outputs/quick   # a few groups in seconds
    braille-collect -m shard=0,1,2,3 hydra/launcher=joblib   # shards in parallel processes; the last one merges
    braille-collect -m shard=0,1 n_shards=2 hydra/launcher=submitit_local
    braille-collect merge=true                               # merge the finished shards of out_dir
    braille-collect validate=outputs/collect/dataset         # or validate=outputs/collect (shards)
    python -m expert experiment=quick seed=3

Re-running the same command resumes: finished shards and groups are skipped.
"""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path

from common.app import hydra_main, resolve_path
from common.workers import prestart
from expert.config import CollectAppConfig
from expert.factory import (
    PAPER,
    claim_collection,
    collect_shard,
    collect_shards,
    merge,
    summarise,
    try_merge_when_complete,
    validate,
)

log = logging.getLogger(__name__)


def run(cfg: CollectAppConfig, out: Path | None = None) -> int:
    """Do what a ``braille-collect`` config asks (validate, merge, one shard or all); returns the exit status."""
    if cfg.validate is not None:
        target = resolve_path(cfg.validate)
        problems = validate(target)
        for p in problems:
            print(f"INVALID: {p}", file=sys.stderr)
        if not problems:
            print(f"valid: {target}")
        return 1 if problems else 0
    root = out if out is not None else resolve_path(cfg.out_dir)
    if cfg.shard is None and not cfg.merge:
        prestart(min(cfg.jobs, cfg.n_shards))  # the workers' fork server imports while the collection is claimed
    claim_collection(cfg, root)  # another config's collection here: stop, naming the fields that differ
    t0 = time.perf_counter()
    if cfg.merge:
        path = merge(cfg, root)
    elif cfg.shard is not None:
        collect_shard(cfg, root, cfg.shard)
        path = try_merge_when_complete(cfg, root)
        if path is None:
            print(f"shard {cfg.shard} complete in {root}; the dataset is merged when all {cfg.n_shards} shards are")
            return 0
    else:
        collect_shards(cfg, root)
        path = merge(cfg, root)
    summary = summarise(root, round(time.perf_counter() - t0, 2))
    ours = summary["ours"]
    print(f"dataset: {path}")
    print(f"groups {ours['groups']} (paper {PAPER['groups']}), images {ours['images']} ({PAPER['images']}), "
          f"accepted {ours['accepted']} ({PAPER['accepted']}), rejected {ours['rejected']} ({PAPER['rejected']}), "
          f"images/group {ours['images_per_group']} ({PAPER['images'] / PAPER['groups']:.2f}), "
          f"groups given up {ours['unaccepted_groups']}")
    print(f"summary: {root / 'summary.json'}")
    return 0


main = hydra_main("collect", CollectAppConfig, run, __name__)

if __name__ == "__main__":
    main()
