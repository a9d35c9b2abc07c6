"""``braille-read``: closed-loop reading in the twin with the learned policy → Table II.

    braille-read policy=outputs/train/policy.pt out_dir=outputs/read
    braille-read strategies=[full,oracle] plates=[en06,zh06]
    braille-read -m 'strategies=[single],[retry],[position],[full],[oracle]'
    python -m learn.read_cli llm.base_url=http://127.0.0.1:8000/v1

Writes ``table2.json``, ``table2.md``, ``table2.png``, ``figures/<strategy>/<plate>.png`` (fused map M
and refined M_r per line, cell grid, wrong cells in red), ``retained/<strategy>/<plate>_l<j>.npz``
(the retained set D: images, measured T_BS, q̂) and ``read_<strategy>.rrd``.
"""

from __future__ import annotations

import hydra
from hydra.core.config_store import ConfigStore
from omegaconf import DictConfig

from learn.reading import ReadAppConfig, run_reading
from plates.hydra_app import output_dir, to_object

ConfigStore.instance().store(name="read_schema", node=ReadAppConfig)


@hydra.main(version_base="1.3", config_path="pkg://conf", config_name="read")
def _app(cfg: DictConfig) -> None:
    app = to_object(cfg, ReadAppConfig)
    out = output_dir(app.out_dir)
    run_reading(app, out)
    print((out / "table2.md").read_text())
    print(f"wrote {out / 'table2.json'}, {out / 'figures'} and the read_*.rrd recordings in {out}")


def main() -> None:
    """Console-script entry point."""
    _app()


if __name__ == "__main__":
    main()
