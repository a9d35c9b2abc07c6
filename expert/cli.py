"""``braille-collect``: scripted-expert demonstrations → a dataset in the LeRobot v3.0 layout.

    braille-collect                                          # the paper's design: 4 shards here, then merge
    braille-collect experiment=quick out_dir=outputs/quick   # a few groups in seconds
    braille-collect -m shard=0,1,2,3 hydra/launcher=joblib   # shards in parallel processes; the last one merges
    braille-collect -m shard=0,1 n_shards=2 hydra/launcher=submitit_local
    braille-collect merge=true                               # merge the finished shards of out_dir
    braille-collect validate=outputs/collect/dataset         # or validate=outputs/collect (shards)
    python -m expert experiment=quick seed=3

Re-running the same command resumes: finished shards and groups are skipped.
"""

from __future__ import annotations

import hydra
from omegaconf import DictConfig

from expert.config import CollectAppConfig
from expert.factory import collect
from plates.hydra_app import to_object

run = collect  # the app's entry point; tests and scripts call it as expert.cli.run


@hydra.main(version_base="1.3", config_path="pkg://conf", config_name="collect")
def _app(cfg: DictConfig) -> None:
    status = run(to_object(cfg, CollectAppConfig))
    if status:
        raise SystemExit(status)


def main() -> None:
    """Console-script entry point."""
    _app()


if __name__ == "__main__":
    main()
