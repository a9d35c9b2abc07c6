"""``braille-read``: closed-loop reading in the twin with the learned policy → Table II.

    braille-read policy=outputs/train/policy.pt out_dir=outputs/read
    braille-read strategies=[full,oracle] plates=[en06,zh06]
    braille-read -m 'strategies=[single],[retry],[position],[full],[oracle]'
    python -m learn.closed_loop llm.base_url=http://127.0.0.1:8000/v1

Writes ``table2.json``, ``table2.md``, ``table2.png``, ``figures/<strategy>/<plate>.png`` (fused map M
and refined M_r per line, cell grid, wrong cells in red), ``retained/<strategy>/<plate>_l<j>.npz``
(the retained set D: images as PNG, measured T_BS, q̂; :func:`learn.closed_loop.retained.load_retained`)
and ``read_<strategy>.rrd``.
"""

from __future__ import annotations

from pathlib import Path

from common.app import hydra_main
from common.workers import jobs_hint, prestart
from learn.closed_loop.config import ReadAppConfig


def _run(app: ReadAppConfig, out: Path) -> None:
    prestart(app.jobs)  # the workers' fork server imports while this process imports and checks
    from learn.closed_loop.run import run_reading

    run_reading(app, out)
    print((out / "table2.md").read_text())
    wrote = [str(out / "table2.json"), str(out / "retained")]
    wrote += [str(out / "figures"), str(out / "table2.png")] if app.figures else []
    wrote += [f"the read_*.rrd recordings in {out}"] if app.record else []
    print(f"wrote {', '.join(wrote)}")


main = hydra_main("read", ReadAppConfig, _run, __name__, workers=lambda argv: jobs_hint(argv, ReadAppConfig.jobs))

if __name__ == "__main__":
    main()
